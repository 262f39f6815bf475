"""Run K of a scenario, flown closed loop in JSBSim: the nominal guidance, the safety
controller over the envelope, the wind, the end of the flight and its results row.

Per run K (every draw from (campaign seed, K), testbed.initial): the initial state; the
wind ([wind_sampling] mode: "sampled" a seeded profile about the mean, its spread
scaled by sample_sigmas and with clip_to_bound kept inside the envelope's bound; "mean";
"calm"; "worst-case" the controller's `worst_wind(state)` inside the bound, re-chosen at
every guidance step), plus JSBSim's MIL-F-8785C turbulence when asked, with the
reference intensities of JSBSim's documentation (light: severity 3, 25 ft/s at 20 ft;
moderate: 4, 50 ft/s; severe: 6, 75 ft/s) and a seed from the run's stream; the
nominal guidance ([guidance] nominal); the safety controller when [controller] enabled.
JSBSim steps at [sim] rate_hz; guidance, controller and wind run at [guidance] rate_hz
and their commands hold in between (testbed.sim steps blind while no contact point can
reach the ground, and checks every step near it).

A run ends at the first ground contact or at a failure, checked at every guidance step:
- "landed": main gear first, every touchdown limit met (TouchdownLimits.check);
- "touchdown_violation": a gear contact with some limit missed (reason: which ones);
- "failure": structural contact (reason naming the part that struck, e.g. "structural
  contact: tail"); stall (V below the flight domain's min speed); leaving the flight
  domain (ceiling, x and y limits, gamma limits, max speed); the simulated-time limit
  [sim] max_time_s;
- "error": the simulation itself failed: a NaN or infinite state, the gear below the
  ground without contact, JSBSim stopping, an exception (reason: its type, with the
  traceback), or the wall-clock limit [sim] max_wall_s.

Workers: `fly_run` takes the loaded Scenario and Envelope (a worker loads them once, from
paths, and flies many runs) and derives what it needs from them once per pair.
"""

import bisect
import copy
import math
import time
import traceback
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path

import numpy as np

from testbed import envelope as envelope_module
from testbed.errors import InputError
from testbed.guidance import Approach, Hold, Pilot
from testbed.initial import initial_state, streams, trim_alpha
from testbed.mcaplog import McapRunWriter
from testbed.record import FlightRecord
from testbed.scenario import check_initial_box
from testbed.sim import RLVSim
from testbed.slow_slices import has_speed_axis, slow_margins
from testbed.store import LOG_FOLDERS, RUNS, WITHOUT_CONTROLLER, run_name
from testbed.stretch import to_grid, to_physical
from testbed.units import FPS_PER_KT, RAD_PER_DEG
from testbed.winds import WindProfile, sample_profile

RUN_COLUMNS = (
    "run_index", "seed", "grp", "h0_ft", "x0_ft", "y0_ft", "v0_fps", "gamma0_rad", "psi0_rad", "margin0",
    "wind_mode", "wind_mean_wx_fps", "wind_mean_wy_fps", "wind_max_fps",
    "outcome", "reason",
    "td_t_s", "td_x_ft", "td_y_ft", "td_sink_fps", "td_speed_fps", "td_psi_rad",
    "ok_sink", "ok_speed", "ok_x", "ok_y", "ok_heading", "ok_contact", "landed",
    "interventions", "intervention_s", "min_margin",
    "sim_s", "steps", "wall_s", "jsbsim_s", "traceback",
)
TURBULENCE = {"none": None, "light": (3, 25.0), "moderate": (4, 50.0), "severe": (6, 75.0)}
_CHECKS = (("sink rate", "ok_sink"), ("speed", "ok_speed"), ("x", "ok_x"), ("y", "ok_y"),
           ("heading", "ok_heading"), ("first contact", "ok_contact"))
_MCAP_FLUSH_ROWS = 256     # guidance steps between MCAP writes (the cost per row is the same)
_BELOW_GROUND_FT = -2.0    # gear this far below the runway without a contact: the model broke


class ProfileWind:
    """A wind profile W_x(h), W_y(h) (ft/s) linear between altitude nodes (ft) and held
    outside them, as a scalar lookup cheap enough for every guidance step."""

    def __init__(self, altitude_ft, wx_fps, wy_fps):
        self.h, self.wx, self.wy = (list(map(float, a)) for a in (altitude_ft, wx_fps, wy_fps))

    def __call__(self, h_ft):
        h = self.h
        i = bisect.bisect_right(h, h_ft)
        if i == 0:
            return self.wx[0], self.wy[0]
        if i == len(h):
            return self.wx[-1], self.wy[-1]
        f = (h_ft - h[i - 1]) / (h[i] - h[i - 1])
        return (self.wx[i - 1] + f * (self.wx[i] - self.wx[i - 1]),
                self.wy[i - 1] + f * (self.wy[i] - self.wy[i - 1]))


@dataclass
class Setup:
    """What every run of one (scenario, envelope) shares, derived once."""

    scenario: object
    envelope: object
    problem: object
    aircraft_root: Path
    metadata: dict
    controller: object = None  # the template SafetyController, built on first use


_cached = None  # the last Setup: a worker flies many runs of one scenario and envelope


def setup(scenario, envelope, envelope_path=None):
    """The Setup of (scenario, envelope), reused while both are the same objects."""
    global _cached
    if _cached is not None and _cached.scenario is scenario and _cached.envelope is envelope:
        return _cached
    xml = Path(scenario.vehicle_xml)
    if xml.name != "rlv.xml" or xml.parent.name != "rlv" or xml.parent.parent.name != "aircraft":
        raise InputError(f"{scenario.source}: [vehicle] folder: JSBSim loads the vehicle from "
                         f"<root>/aircraft/rlv/rlv.xml; {xml} is not laid out so")
    check_initial_box(scenario)
    raw = scenario.raw
    if raw["controller"]["source"] == "6d" and envelope.sixd is None:
        raise InputError(f"{scenario.source}: [controller] source = '6d', but the envelope has no 6D "
                         "value function (set [envelope] sixd_grid)")
    problem = envelope_module.Problem.from_scenario(scenario)
    source = Path(scenario.source)
    metadata = {
        "scenario": scenario.name, "scenario_file": str(source),
        "scenario_sha256": scenario.sha256,
        "seed": int(raw["campaign"]["seed"]),
        "code_version": f"glideback {version('glideback')}, envelope code {envelope_module.code_version()}",
        "vehicle_sha256": problem.vehicle.sha256,
        "envelope_file": str(envelope_path) if envelope_path else "",
        "envelope_key": str(envelope.meta.get("key", "")),
        "guidance": raw["guidance"]["nominal"], "controller": bool(raw["controller"]["enabled"]),
        "controller_margin": raw["controller"]["margin"], "wind_mode": raw["wind_sampling"]["mode"],
        "turbulence": raw["wind_sampling"]["turbulence"],
        "sim_rate_hz": raw["sim"]["rate_hz"], "guidance_rate_hz": raw["guidance"]["rate_hz"],
    }
    _cached = Setup(scenario, envelope, problem, xml.parent.parent.parent, metadata)
    return _cached


def _wind(setup_, rng):
    """The run's steady wind: a ProfileWind, or None for calm and worst-case."""
    raw, wind = setup_.scenario.raw["wind_sampling"], setup_.problem.wind
    if raw["mode"] == "mean" or (raw["mode"] == "sampled" and raw["sample_sigmas"] == 0.0):
        return ProfileWind(wind.altitude_ft, wind.mean_wx_fps, wind.mean_wy_fps)
    if raw["mode"] != "sampled":
        return None
    spread = raw["sample_sigmas"]
    scaled = WindProfile(wind.altitude_ft, wind.mean_wx_fps, wind.mean_wy_fps,
                         wind.sigma_wx_fps * spread, wind.sigma_wy_fps * spread, wind.source)
    sampled = sample_profile(scaled, rng, clip=raw["clip_to_bound"], k=setup_.problem.wind_bound_sigmas / spread)
    return ProfileWind(sampled.altitude_ft, sampled.wx_fps, sampled.wy_fps)


def _guidance(setup_, rng):
    s, g = setup_.scenario, setup_.scenario.raw["guidance"]
    d = s.domain
    if g["nominal"] == "approach":
        return Approach.for_vehicle(setup_.problem.vehicle, s.runway.elevation_ft)
    if g["nominal"] == "pilot":
        return Pilot(rng, (d.min_alpha_rad, d.max_alpha_rad), (-d.max_bank_rad, d.max_bank_rad),
                     g["pilot_min_hold_s"], g["pilot_max_hold_s"])
    return Hold(g["hold_alpha_deg"] * RAD_PER_DEG, g["hold_bank_deg"] * RAD_PER_DEG)


def _controller(setup_):
    """A fresh SafetyController for one run. Building one compiles the envelope's systems
    (about 0.2 s), so the Setup keeps a template and each run gets a shallow copy that
    shares its policy and starts with no interventions."""
    if setup_.controller is None:
        from testbed.safety import SafetyController
        c = setup_.scenario.raw["controller"]
        setup_.controller = SafetyController(setup_.envelope, setup_.problem, c["margin"], c["hysteresis"], c["source"],
                                             c["lead_s"], c["look_ahead_s"])
    controller = copy.copy(setup_.controller)
    controller.interventions = []
    return controller


def fly_run(scenario, run_index, out_dir, envelope, envelope_path=None, log_mcap=None, log_rerun_record=False,
            log_part_tag="", table=RUNS):
    """Fly run K of the scenario in JSBSim, closed loop; returns one results row (a dict
    with exactly RUN_COLUMNS).

    table: the store's table the row goes to (testbed.store): RUNS flies the scenario as
    written; WITHOUT_CONTROLLER flies run K with the safety controller off (its start,
    wind and nominal commands are run K's all the same: [controller] compare_without).
    out_dir: the campaign folder; the MCAP log goes to out_dir/runs/run-K.mcap (under
    runs-without-controller/ for WITHOUT_CONTROLLER) when log_mcap is None and [logging]
    mcap is true, or when log_mcap is True; log_mcap may also be the path of the file
    itself (`glideback fly` writes run.mcap), or False.
    envelope_path: the envelope file, for the log's metadata. log_rerun_record: return
    (row, FlightData) instead, the flight for the campaign's rerun recording (picklable).
    log_part_tag: the MCAP log is written as run-K.mcap.<tag>.part until it is complete
    (testbed.mcaplog), for attempts of one run that may fly at once (on a Dask cluster).
    Bad inputs raise InputError before the flight; a run that breaks is a row with
    outcome "error"."""
    wall0 = time.perf_counter()
    s = setup(scenario, envelope, envelope_path)
    if log_mcap is None:
        log_mcap = bool(scenario.raw["logging"]["mcap"])
    if table not in LOG_FOLDERS:
        raise ValueError(f"table {table!r}: expected one of {', '.join(LOG_FOLDERS)}")
    mcap_path = (Path(out_dir) / LOG_FOLDERS[table] / f"run-{run_index}.mcap") if log_mcap is True else (
        Path(log_mcap) if log_mcap else None)
    rngs = streams(scenario, run_index)
    state0, margin0, group = initial_state(scenario, envelope, run_index, rngs["initial"])
    wind = _wind(s, rngs["wind"])
    guidance = _guidance(s, rngs["pilot"])
    worst = scenario.raw["wind_sampling"]["mode"] == "worst-case"
    filtering = bool(scenario.raw["controller"]["enabled"]) and table != WITHOUT_CONTROLLER
    controller = _controller(s) if (filtering or worst) else None
    guard = controller if filtering else None  # the one that filters the nominal command
    turb = TURBULENCE[scenario.raw["wind_sampling"]["turbulence"]]
    if turb is not None:
        turb = (turb[0], turb[1], int(rngs["turbulence"].integers(1, 2**31 - 1)))
    wind0 = controller.worst_wind(state0) if worst else (wind(state0[0]) if wind else (0.0, 0.0))
    d = scenario.domain
    sim = RLVSim(state0, trim_alpha(s.problem.vehicle, state0, scenario.runway.elevation_ft,
                                    (d.min_alpha_rad, d.max_alpha_rad)),
                 runway=scenario.runway, wind0=wind0, dt=1.0 / scenario.raw["sim"]["rate_hz"],
                 aircraft_root=s.aircraft_root, turbulence=turb)
    record = FlightRecord({**s.metadata, "run_index": int(run_index), "table": table, "group": group,
                           "margin0": margin0 if math.isfinite(margin0) else None,
                           **({"controller": False} if table == WITHOUT_CONTROLLER else {})})
    record.event(0.0, "start", group=group, state0=[float(v) for v in state0],
                 margin0=margin0 if math.isfinite(margin0) else None)
    if mcap_path is not None:
        mcap_path.parent.mkdir(parents=True, exist_ok=True)
        with McapRunWriter(mcap_path, record, every=scenario.raw["logging"]["every_steps"],
                           part_tag=log_part_tag) as writer:
            end = _loop(s, sim, record, guidance, guard, wind, worst, writer, wall0, controller)
    else:
        end = _loop(s, sim, record, guidance, guard, wind, worst, None, wall0, controller)
    data = record.finish()
    row = _row(s, run_index, state0, margin0, group, data, sim, guard, end, wall0)
    return (row, data) if log_rerun_record else row


@dataclass
class _End:
    outcome: str
    reason: str
    touchdown: object = None
    checks: dict = None
    traceback: str = ""


def _loop(s, sim, record, guidance, controller, wind, worst, writer, wall0, wind_oracle):
    """Fly until the flight ends; records every guidance step (and the final sample) and
    the events. controller: the SafetyController that filters the nominal command, or
    None; wind_oracle: the one whose worst_wind the worst-case wind mode flies (the
    controller, or an unused one with the controller off). Returns the _End."""
    scn = s.scenario
    raw = scn.raw
    every = round(raw["sim"]["rate_hz"] / raw["guidance"]["rate_hz"])
    t_max, wall_max = raw["sim"]["max_time_s"], raw["sim"]["max_wall_s"]
    envelope, domain, source = s.envelope, scn.domain, raw["controller"]["source"]
    filtering = controller is not None
    decide = controller.decide if filtering else None
    append, clock, isfinite = record.append, time.perf_counter, math.isfinite
    sample = sim.read()
    alpha = bank = 0.0
    intervening, end = False, None
    try:
        while True:
            state, t = sample.state, sample.t
            if worst:
                sim.set_wind(*wind_oracle.worst_wind(state))
            elif wind is not None:
                sim.set_wind(*wind(state[0]))
            nominal_alpha, nominal_bank = guidance(sample)
            if filtering:
                attitude = (sample.alpha, sample.bank, sample.alpha_rate, sample.bank_rate)
                alpha, bank, now_intervening, margin = decide(t, state, nominal_alpha, nominal_bank, attitude,
                                                              sample.wind)
            else:
                alpha, bank, now_intervening = nominal_alpha, nominal_bank, False
                margin = float(envelope.margin(state, source))
            if now_intervening != intervening:
                record.event(t, "intervention_start" if now_intervening else "intervention_end", margin=_json_number(margin))
                intervening = now_intervening
            sim.command(alpha, bank)
            append(t, state, alpha, bank, sample.alpha, sample.bank, sample.wind, margin, margin >= 0.0, intervening)
            if writer is not None and len(record) % _MCAP_FLUSH_ROWS == 0:
                writer.update()
            sample = sim.step(every)
            end = _ended(sim, sample, domain, scn.touchdown, t_max)
            if end is None and clock() - wall0 > wall_max:
                end = _End("error", f"wall-clock limit: {wall_max:g} s")
            if end is not None:
                break
    except Exception as exc:  # the simulation broke: a row with the traceback, the log closed cleanly
        end = _End("error", type(exc).__name__, traceback=traceback.format_exc())
    final = sample.state
    # the final sample, unless non-finite or already recorded (a step that raised leaves the last one)
    if all(isfinite(v) for v in final) and (len(record) == 0 or record.t[-1] < sample.t):
        margin = float(envelope.margin(final, source))
        append(sample.t, final, alpha, bank, sample.alpha, sample.bank, sample.wind, margin, margin >= 0.0, intervening)
    if intervening:
        record.event(sample.t, "intervention_end", margin=None)
    if end.touchdown is not None:
        td = end.touchdown
        record.event(max(td.t, record.events[-1].t), "touchdown", t_s=float(td.t), x_ft=float(td.x), y_ft=float(td.y),
                     sink_rate_fps=float(td.sink_rate), speed_fps=float(td.V), speed_kt=float(td.V / FPS_PER_KT),
                     psi_deg=math.degrees(td.psi), first_contact=td.first_contact, part=td.part,
                     checks={name: {"value": v, "limit": lim, "ok": bool(ok)} for name, (v, lim, ok) in end.checks.items()},
                     landed=end.outcome == "landed")
    if end.outcome != "landed":
        record.event(max(sample.t, record.events[-1].t), "failure", outcome=end.outcome, reason=end.reason)
    return end


def _ended(sim, sample, domain, limits, t_max):
    """The _End of the flight after this step, or None while it goes on."""
    td = sim.touchdown
    if td is not None:
        checks = limits.check(td)
        failed = [name for name, (_v, _l, ok) in checks.items() if not ok]
        if td.first_contact == "structure":
            return _End("failure", f"structural contact: {td.part}" if td.part else "structural contact", td, checks)
        return _End("touchdown_violation" if failed else "landed", ", ".join(failed), td, checks)
    state = sample.state.tolist()
    if not math.isfinite(sum(state)):  # a NaN or an infinity anywhere makes the sum non-finite
        return _End("error", "non-finite state")
    if state[0] < _BELOW_GROUND_FT:
        return _End("error", f"gear {-state[0]:.1f} ft below the runway without a ground contact")
    reason = domain.why_outside(state)
    if reason:
        return _End("failure", reason)
    if sample.t >= t_max:
        return _End("failure", f"time limit: {t_max:g} s simulated")
    return None


def _json_number(v):
    return float(v) if math.isfinite(v) else None


def _row(s, run_index, state0, margin0, group, data, sim, controller, end, wall0):
    raw = s.scenario.raw
    wind = data.wind
    speed = np.hypot(wind[:, 0], wind[:, 1]) if len(data) else np.zeros(1)
    flown = data.margin[:-1] if len(data) > 1 else data.margin  # the last row is the final sample
    finite = flown[np.isfinite(flown)]
    row = dict(run_index=int(run_index), seed=int(raw["campaign"]["seed"]), grp=group,
               h0_ft=float(state0[0]), x0_ft=float(state0[1]), y0_ft=float(state0[2]), v0_fps=float(state0[3]),
               gamma0_rad=float(state0[4]), psi0_rad=float(state0[5]), margin0=float(margin0),
               wind_mode=raw["wind_sampling"]["mode"],
               wind_mean_wx_fps=float(wind[:, 0].mean()) if len(data) else 0.0,
               wind_mean_wy_fps=float(wind[:, 1].mean()) if len(data) else 0.0,
               wind_max_fps=float(speed.max()),
               outcome=end.outcome, reason=end.reason, traceback=end.traceback)
    td = end.touchdown
    row.update(td_t_s=None, td_x_ft=None, td_y_ft=None, td_sink_fps=None, td_speed_fps=None, td_psi_rad=None,
               **{column: None for _name, column in _CHECKS})
    if td is not None:
        row.update(td_t_s=float(td.t), td_x_ft=float(td.x), td_y_ft=float(td.y), td_sink_fps=float(td.sink_rate),
                   td_speed_fps=float(td.V), td_psi_rad=float(td.psi), **{column: int(end.checks[name][2]) for name, column in _CHECKS})
    row["landed"] = int(end.outcome == "landed")
    spans = list(controller.interventions) if controller is not None else []
    t_end = float(data.t[-1]) if len(data) else 0.0
    row.update(interventions=len(spans),
               intervention_s=float(sum((t_end if b is None else b) - a for a, b in spans)),
               min_margin=float(finite.min()) if finite.size else float("nan"),
               sim_s=t_end, steps=round(t_end / sim.dt), wall_s=time.perf_counter() - wall0,
               jsbsim_s=sim.jsbsim_s)
    return {k: row[k] for k in RUN_COLUMNS}


def envelope_slice(envelope, points_h=41, per_cell_x=2):
    """Points (m, 3) with columns (h, x, y) in ft on the boundary of the slow safe set in
    the plane y = 0 at psi = 0 (heading down the runway): where the slow margin
    (testbed.slow_slices) changes sign between neighbouring nodes of a sampling of
    (h >= 0, x), in x the grid's nodes and per_cell_x samples a cell (so the margin is
    linear between samples and the crossing exact), in h points_h uniform in its grid
    coordinate (the energy-aware value: its stored levels), linearly interpolated. A cheap picture of the envelope's reach for the rerun view; computed
    once per envelope."""
    stretch = envelope.meta.get("stretch", {})
    (hs, hc), (xs, xc) = (tuple(stretch.get(k, (0.0, 0.0))) for k in ("h", "x"))
    lo, hi = envelope.slow.grid.lo, envelope.slow.grid.hi
    if has_speed_axis(envelope):  # its h axis is the index of its levels
        levels = np.asarray(envelope.slow.metadata["levels_ft"], dtype=np.float64)
        heights = levels[levels >= -1e-6]
        gh = np.arange(len(heights), dtype=np.float64)
        def height(g):
            return np.interp(g, gh, heights)
    else:
        gh = np.linspace(max(float(lo[0]), float(to_grid(0.0, hs, hc))), float(hi[0]), points_h)
        def height(g):
            return to_physical(g, hs, hc)
    edge = 1e-9 * (float(hi[1]) - float(lo[1]))  # off the grid by round-off reads NaN
    gx = np.linspace(float(lo[1]) + edge, float(hi[1]) - edge, per_cell_x * (envelope.slow.grid.shape[1] - 1) + 1)
    mesh_h, mesh_x = np.meshgrid(gh, gx, indexing="ij")
    states = np.zeros((mesh_h.size, 6))
    states[:, 0], states[:, 1] = height(mesh_h.ravel()), to_physical(mesh_x.ravel(), xs, xc)
    v = slow_margins(envelope, states).reshape(mesh_h.shape)
    out = []
    for axis in (0, 1):  # crossings between neighbours along h, then along x
        a, b = (v[:-1], v[1:]) if axis == 0 else (v[:, :-1], v[:, 1:])
        i, j = np.nonzero((a > 0.0) != (b > 0.0))
        f = a[i, j] / (a[i, j] - b[i, j])
        h = gh[i] + (f * (gh[i + 1] - gh[i]) if axis == 0 else 0.0)
        x = gx[j] + (f * (gx[j + 1] - gx[j]) if axis == 1 else 0.0)
        out.append(np.column_stack([height(h), to_physical(x, xs, xc), np.zeros(len(i))]))
    return np.concatenate(out)


def default_out(name, run_index, table=RUNS):
    """`glideback fly`'s default folder, runs/<name>-fly/run-K (run-K-without-controller
    for the twin without the controller): beside the campaign's runs/<name>, not in it (a
    campaign refuses a folder that holds anything but itself)."""
    return Path("runs") / f"{name}-fly" / f"run-{run_name(run_index, table)}"


def fly_command(args):
    """`glideback fly SCENARIO.toml --run K [--out DIR] [--without-controller]`: exit code
    0 if run K landed within every constraint, 1 otherwise (InputError: 2, by the caller)."""
    from testbed import scenario as scenario_module
    from testbed.rerunlog import write_rerun

    scn = scenario_module.load(args.scenario)
    check_initial_box(scn)  # before the envelope, which may take minutes
    runs = scn.raw["campaign"]["runs"]
    if not 0 <= args.run_index < runs:
        raise InputError(f"{scn.source}: --run {args.run_index}: the scenario has runs 0 to {runs - 1} ([campaign] runs = {runs})")
    if args.without_controller and not scn.raw["controller"]["enabled"]:
        raise InputError(f"{scn.source}: --without-controller: the scenario's controller is off already "
                         "([controller] enabled = false); fly it without the flag")
    problem = envelope_module.Problem.from_scenario(scn)
    env, env_path, _loaded = envelope_module.compute_or_load(problem, envelope_module.cache_dir(), progress=lambda m: print(m, flush=True))
    table = WITHOUT_CONTROLLER if args.without_controller else RUNS
    out = Path(args.out) if args.out else default_out(scn.name, args.run_index, table)
    # fly_run makes `out` when it opens the log, after every input check: a bad input leaves no folder
    row, data = fly_run(scn, args.run_index, out, env, env_path, log_mcap=out / "run.mcap", log_rerun_record=True,
                        table=table)
    write_rerun(out / "run.rrd", [data], runway_box_ft=scn.touchdown.x_half_ft, envelope_slice=envelope_slice(env),
                every=scn.raw["logging"]["every_steps"])
    raw = scn.raw
    print(f"run {args.run_index} of {scn.name}: start {row['grp']} (margin {row['margin0']:.3f}) at h = {row['h0_ft']:.0f} ft, "
          f"x = {row['x0_ft']:.0f} ft, y = {row['y0_ft']:.0f} ft, V = {row['v0_fps'] / FPS_PER_KT:.0f} kt, "
          f"gamma = {math.degrees(row['gamma0_rad']):.1f} deg, psi = {math.degrees(row['psi0_rad']):.1f} deg; "
          f"{raw['guidance']['nominal']} guidance, controller "
          f"{'on' if raw['controller']['enabled'] and table == RUNS else 'off'}, "
          f"wind {row['wind_mode']} (mean {row['wind_mean_wx_fps']:.1f}, {row['wind_mean_wy_fps']:.1f} ft/s, "
          f"max {row['wind_max_fps']:.1f} ft/s), turbulence {raw['wind_sampling']['turbulence']}")
    touchdowns = [e for e in data.events if e.kind == "touchdown"]
    if touchdowns:
        td = touchdowns[0]
        print(f"touchdown at t = {td.detail['t_s']:.2f} s")
        width = max(len(k) for k in td.detail["checks"])
        for name, c in td.detail["checks"].items():
            print(f"  {name:<{width}}  {c['value']:>12}  {c['limit']:<18} {'ok' if c['ok'] else 'VIOLATED'}")
    print(f"outcome: {row['outcome']}" + (f" ({row['reason']})" if row["reason"] else "")
          + (" - landed within every constraint" if row["landed"] else ""))
    print(f"safety controller: {row['interventions']} interventions, {row['intervention_s']:.1f} s in control; "
          f"min margin {row['min_margin']:.3f}")
    print(f"{row['sim_s']:.1f} s flown in {row['wall_s']:.2f} s wall ({row['jsbsim_s']:.2f} s in JSBSim); "
          f"wrote {out / 'run.mcap'} and {out / 'run.rrd'}")
    return 0 if row["landed"] else 1


def view_command(args):
    """`glideback view FILE`: the rerun viewer on a recording; waits for it to close."""
    from testbed.rerunlog import view
    return view(args.file).wait()
