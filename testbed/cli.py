"""The `glideback` command."""

import argparse
import math
import sys
from importlib.metadata import version

from testbed.errors import InputError
from testbed.units import FPS_PER_KT


def _glide(args):
    from testbed.closedloop import fly
    from testbed.constraints import TouchdownLimits
    from testbed.geodesy import Runway
    from testbed.guidance import Approach
    from testbed.sim import RLVSim
    from testbed.vehicle import load_vehicle

    runway = Runway()
    vehicle = load_vehicle()
    state0 = [args.h_ft, args.x_ft, args.y_ft, args.speed_kt * FPS_PER_KT,
              math.radians(args.gamma_deg), math.radians(args.psi_deg)]
    sim = RLVSim(state0, alpha0=math.radians(6.0), runway=runway,
                 wind0=(args.wind_x_fps, args.wind_y_fps))
    print(f"glide-back from h = {args.h_ft:.0f} ft, x = {args.x_ft:.0f} ft, y = {args.y_ft:.0f} ft, "
          f"V = {args.speed_kt:.0f} kt, gamma = {args.gamma_deg:.1f} deg, psi = {args.psi_deg:.1f} deg, "
          f"wind ({args.wind_x_fps:.1f}, {args.wind_y_fps:.1f}) ft/s; JSBSim at {1 / sim.dt:.0f} Hz, approach guidance")
    flight = fly(sim, Approach.for_vehicle(vehicle, runway.elevation_ft), t_max_s=args.time_limit_s)
    td = flight.touchdown
    if td is None:
        print(f"no touchdown within {args.time_limit_s:.0f} s")
        return 1
    print(f"touchdown at t = {td.t:.2f} s")
    results = TouchdownLimits().check(td)
    width = max(len(k) for k in results)
    for name, (value, limit, ok) in results.items():
        print(f"  {name:<{width}}  {value:>12}  {limit:<18} {'ok' if ok else 'VIOLATED'}")
    landed = all(ok for _v, _l, ok in results.values())
    print("landed within every constraint" if landed else "touchdown outside the constraints")
    return 0 if landed else 1


def _envelope(args):
    from testbed.envelope_cli import run

    return run(args)


def build_parser():
    parser = argparse.ArgumentParser(
        prog="glideback",
        description="Safe glide-back landing envelopes for a reusable launch vehicle: "
                    "HJI reachability, a safety controller, and JSBSim simulation.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {version('glideback')}")
    sub = parser.add_subparsers(dest="command", required=True)
    glide = sub.add_parser("glide", help="fly one straight-in JSBSim glide-back under the approach guidance and print its touchdown figures")
    glide.add_argument("--h-ft", type=float, default=4000.0, help="initial height above the runway (main gear), ft")
    glide.add_argument("--x-ft", type=float, default=-25000.0, help="initial distance along the runway axis, ft (negative: before the threshold)")
    glide.add_argument("--y-ft", type=float, default=1500.0, help="initial cross-track offset, ft (positive: right)")
    glide.add_argument("--speed-kt", type=float, default=250.0, help="initial airspeed, kt")
    glide.add_argument("--gamma-deg", type=float, default=-9.0, help="initial flight-path angle, deg")
    glide.add_argument("--psi-deg", type=float, default=-5.0, help="initial heading relative to the runway, deg")
    glide.add_argument("--wind-x-fps", type=float, default=-10.0, help="steady wind along the runway, ft/s (negative: headwind)")
    glide.add_argument("--wind-y-fps", type=float, default=5.0, help="steady crosswind, ft/s (positive: towards the right)")
    glide.add_argument("--time-limit-s", type=float, default=600.0, help="give up after this simulated time, s")
    glide.set_defaults(run=_glide)
    env = sub.add_parser("envelope", help="compute (or load from the cache) a scenario's envelope, write it and its figures")
    env.add_argument("scenario", help="scenario file (TOML)")
    env.add_argument("--out", help="output directory (default runs/<scenario name>-envelope)")
    env.add_argument("--convergence", action="store_true", help="also run the grid-convergence study")
    env.add_argument("--fast-sizes", default="30,45,60,90", help="convergence: fast grid sizes, comma-separated, each points per axis or a shape such as 25x31x25")
    env.add_argument("--slow-sizes", default="20,30,40", help="convergence: slow grid sizes, comma-separated, each points per axis or a shape such as 31x51x37x72")
    env.add_argument("--no-figures", action="store_true", help="skip the figures (and the calm-wind envelope they need)")
    env.set_defaults(run=_envelope)
    camp = sub.add_parser("campaign", help="fly a scenario's Monte-Carlo campaign into a results store, then write its report")
    camp.add_argument("scenario", help="scenario file (TOML)")
    camp.add_argument("--out", help="output folder (default runs/<scenario name>)")
    camp.add_argument("--workers", type=int, help="local worker processes (default: one per CPU; 1 flies in this process)")
    camp.add_argument("--scheduler", metavar="ADDRESS", help="fly on the Dask cluster of this scheduler (e.g. tcp://host:8786) instead")
    camp.add_argument("--resume", action="store_true", help="continue the campaign in --out: fly only the runs not yet stored")
    camp.set_defaults(run=_campaign)
    rep = sub.add_parser("report", help="rebuild summary.json, summary.md and the plots of a campaign folder from its store")
    rep.add_argument("dir", help="the campaign's output folder")
    rep.add_argument("--csv", action="store_true", help="also export the store to results.csv (and results-without-controller.csv with [controller] compare_without)")
    rep.set_defaults(run=_report)
    fly = sub.add_parser("fly", help="fly run K of a scenario in JSBSim, closed loop, log it to MCAP and rerun, and print its touchdown figures")
    fly.add_argument("scenario", help="scenario file (TOML)")
    fly.add_argument("--run", dest="run_index", type=int, required=True, metavar="K", help="the run index: its initial state and wind are drawn from the scenario's seed and K")
    fly.add_argument("--out", help="output folder for run.mcap and run.rrd (default runs/<scenario name>-fly/run-K, run-K-without-controller with --without-controller)")
    fly.add_argument("--without-controller", action="store_true", help="fly run K with the safety controller off (the same start, wind and nominal commands): the twin a campaign flies with [controller] compare_without")
    fly.set_defaults(run=_fly)
    view = sub.add_parser("view", help="open a rerun recording (.rrd) in the rerun viewer")
    view.add_argument("file", help="the .rrd file, or a campaign folder (all its .rrd files, one recording)")
    view.set_defaults(run=_view)
    keys = sub.add_parser("scenario-keys", help="print every scenario key: its section, type, default, allowed values and meaning")
    keys.set_defaults(run=_scenario_keys)
    rec = sub.add_parser("recover", help="rewrite the readable messages of a truncated or damaged MCAP file (e.g. a killed run's .part) into a new, valid MCAP file")
    rec.add_argument("file", help="the damaged MCAP file")
    rec.add_argument("--out", help="the new file (default <name>.recovered.mcap beside it)")
    rec.set_defaults(run=_recover)
    return parser


def _scenario_keys(_args):
    from testbed.scenario import schema_text

    print(schema_text())
    return 0


def _recover(args):
    from testbed.recover import cli

    return cli(args)


def _fly(args):
    from testbed.flyrun import fly_command

    return fly_command(args)


def _view(args):
    from testbed.flyrun import view_command

    return view_command(args)


def _campaign(args):
    from testbed.campaign import cli

    return cli(args)


def _report(args):
    from testbed.report import cli

    return cli(args)


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except InputError as exc:
        print(f"glideback: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
