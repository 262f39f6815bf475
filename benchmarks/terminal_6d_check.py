"""The two-time-scale decomposition checked against a 6-D value on the final approach.

Below the energy-aware march's terminal top (quickstart.toml: 113 ft;
quickstart-gamma-state.toml: 896 ft) its value
(testbed.energy_terminal) is a function of all six states: h marched, (x, y, psi, V,
gamma) on its grid, with the same touchdown set, flight domain and wind bound as the
decomposition. There it is a direct 6-D reach-avoid value that resolves the +/-100 ft box
and the flare, which the HJ grid of `[envelope] sixd_grid` cannot on this machine
(docs/envelope.md). For random states of a final-approach box that both cover, this
counts how often the decomposition (the default V-free envelope, the fast and slow
problems' min) and the 6-D value (the terminal reading alone) agree on inside and
outside. Where they differ, the point-mass model flown from the state with each
envelope's own command against its own worst-case wind tells which one is right: a
state that some command lands is capturable, whatever a value says.

    NUMBA_NUM_THREADS=1 python benchmarks/terminal_6d_check.py [--states 3000] [--flights 150]

The default pair checks the V-free decomposition below 113 ft. The shipped energy-aware
decomposition (quickstart.toml: the fast value and the 5-D slow value (h, x, y, psi, V)
above its terminal top) is checked where it is a decomposition, between its top and
quickstart-gamma-state.toml's, against that envelope's 6-D value:

    NUMBA_NUM_THREADS=1 python benchmarks/terminal_6d_check.py --decomposition scenarios/quickstart.toml \
        --sixd scenarios/quickstart-gamma-state.toml --min-height-ft 118 --x-min-ft -9000

scenarios/quickstart-6d.toml carries the terminal march (gamma a state) up to the domain's
ceiling, on a gamma axis from -25 deg: its value is 6-D over the whole domain, and checks
the shipped decomposition everywhere above its terminal top (the starts' box among them):

    NUMBA_NUM_THREADS=1 python benchmarks/terminal_6d_check.py --decomposition scenarios/quickstart.toml \
        --sixd scenarios/quickstart-6d.toml --min-height-ft 118 --x-min-ft -16000 \
        --box y_ft=-3000,3000 --box gamma_deg=-20,-1 --box heading_deg=-30,30 --box speed_kt=150,250 \
        [--figure docs/figures/sixd-check-slices.png]

--figure also draws the four classes on two slices of the box (docs/envelope.md).

Prints one JSON object as its last line.
"""

import argparse
import json
import math
import time

import numpy as np

from consistency import outcome
from testbed import energy_read, envelope, scenario
from testbed.safety import Policy, fly_point_mass
from testbed.units import FPS_PER_KT

# the final-approach box of the draws: h (ft) from --min-height-ft to 5 ft below the
# terminal top; x (ft, from --x-min-ft), y (ft); V (kt); gamma (deg, the terminal march's
# gamma axis); psi (deg)
BOX = {"x_ft": (-4000.0, 100.0), "y_ft": (-200.0, 200.0), "speed_kt": (150.0, 230.0),
       "gamma_deg": (-11.5, -1.0), "heading_deg": (-15.0, 15.0)}


def load(path):
    """(problem, envelope) of a scenario file, the envelope computed or loaded."""
    problem = envelope.Problem.from_scenario(scenario.load(path))
    env, _path, _loaded = envelope.compute_or_load(problem, envelope.cache_dir(), progress=lambda _m: None)
    return problem, env


def draw(rng, n, box, bottom_ft, high_ft):
    """n states (h, x, y, V, gamma, psi) uniform in box from bottom_ft to high_ft, in ft,
    ft/s, rad."""
    lo = np.array([bottom_ft, box["x_ft"][0], box["y_ft"][0], box["speed_kt"][0] * FPS_PER_KT,
                   math.radians(box["gamma_deg"][0]), math.radians(box["heading_deg"][0])])
    hi = np.array([high_ft, box["x_ft"][1], box["y_ft"][1], box["speed_kt"][1] * FPS_PER_KT,
                   math.radians(box["gamma_deg"][1]), math.radians(box["heading_deg"][1])])
    return rng.uniform(lo, hi, size=(n, 6))


def box_range(text):
    """(key, (lo, hi)) of a --box KEY=LO,HI argument."""
    key, _, bounds = text.partition("=")
    try:
        lo, hi = (float(b) for b in bounds.split(","))
    except ValueError:
        raise SystemExit(f"--box {text}: expected KEY=LO,HI with two numbers") from None
    if key not in BOX or not lo < hi:
        raise SystemExit(f"--box {text}: expected KEY one of {', '.join(BOX)} and LO < HI")
    return key, (lo, hi)


CLASS_COLOURS = {"both inside": "tab:green", "decomposition only": "tab:orange", "6-D only": "tab:blue",
                 "both outside": "0.85"}


def classes_of(m_dec, m_six):
    """Each state's class, an index into CLASS_COLOURS (-1 where either margin is NaN:
    off a grid)."""
    in_dec, in_six = m_dec > 0.0, m_six > 0.0
    index = np.where(in_dec, np.where(in_six, 0, 1), np.where(in_six, 2, 3))
    return np.where(np.isfinite(m_dec) & np.isfinite(m_six), index, -1)


def draw_figure(path, dec, six, box, low_ft, high_ft, speed_kt, gamma_deg, height_ft):
    """The classes on two slices at airspeed speed_kt, flight-path angle gamma_deg and
    heading 0: (x, h) at y = 0 from low_ft to high_ft, and (x, y) at h = height_ft, over
    the draw box's x and y; a PNG at path."""
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    xs = np.linspace(box["x_ft"][0], box["x_ft"][1], 241)
    slices = {"h": (np.linspace(low_ft, high_ft, 161), 0), "y": (np.linspace(box["y_ft"][0], box["y_ft"][1], 161), 2)}
    fig = Figure(figsize=(13.0, 5.0), layout="constrained")
    colours = ListedColormap(["white"] + list(CLASS_COLOURS.values()))
    for ax, (name, (other, column)) in zip(fig.subplots(1, 2), slices.items()):
        X, O = np.meshgrid(xs, other)
        states = np.zeros((X.size, 6))
        states[:, 0] = height_ft if name == "y" else O.ravel()
        states[:, 1], states[:, 3], states[:, 4] = X.ravel(), speed_kt * FPS_PER_KT, math.radians(gamma_deg)
        if name == "y":
            states[:, 2] = O.ravel()
        m_dec, m_six = dec.margin(states), energy_read.reads(states, *envelope.energy_read_args(six))
        ax.pcolormesh(X, O, classes_of(m_dec, m_six).reshape(X.shape) + 1, cmap=colours, vmin=0, vmax=4,
                      shading="nearest")
        ax.set_xlabel("x (ft)")
        ax.set_ylabel("h (ft)" if name == "h" else "y right (ft)")
        ax.set_title("y = 0" if name == "h" else f"h = {height_ft:.0f} ft", fontsize="medium")
    fig.legend(handles=[Patch(color=c, label=n) for n, c in CLASS_COLOURS.items()] +
               [Patch(facecolor="white", edgecolor="0.5", label="off a grid")], loc="outside right")
    fig.suptitle(f"inside the decomposition and the 6-D value at {speed_kt:g} kt, gamma {gamma_deg:g} deg, heading 0")
    fig.savefig(path, dpi=100)


def medians(states, m_dec, m_six):
    """Where a class lies: the medians of its states (h ft, x ft, |y| ft, V kt, gamma deg,
    |psi| deg) and of both margins; None for an empty class."""
    if not len(states):
        return None
    columns = (states[:, 0], states[:, 1], np.abs(states[:, 2]), states[:, 3] / FPS_PER_KT, np.degrees(states[:, 4]),
               np.degrees(np.abs(states[:, 5])), m_dec, m_six)
    names = ("h_ft", "x_ft", "abs_y_ft", "speed_kt", "gamma_deg", "abs_heading_deg", "decomposition_margin",
             "sixd_margin")
    return {name: round(float(np.median(c)), 3) for name, c in zip(names, columns)}


def landings(states, policies, limits):
    """For each state, whether the point mass lands within every limit flown by each
    policy (problem, Policy) against that policy's worst-case wind: (n, len(policies)) bool."""
    landed = np.zeros((len(states), len(policies)), dtype=bool)
    for i, s in enumerate(states):
        for j, (problem, policy) in enumerate(policies):
            td, _worst, _end = fly_point_mass(policy, problem, s, worst_wind=True)
            landed[i, j] = td is not None and outcome(limits, td) == "landed"
    return landed


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--decomposition", default="scenarios/quickstart-v-free.toml")
    parser.add_argument("--sixd", default="scenarios/quickstart.toml",
                        help="an energy-aware scenario with a terminal march")
    parser.add_argument("--states", type=int, default=3000)
    parser.add_argument("--flights", type=int, default=150, help="states of each class flown (at most)")
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--min-height-ft", type=float, default=5.0, help="the lowest height drawn (ft)")
    parser.add_argument("--max-height-ft", type=float, default=None,
                        help="the highest height drawn (ft; default and at most: 5 ft below the terminal top)")
    parser.add_argument("--x-min-ft", type=float, default=BOX["x_ft"][0], help="the farthest x drawn (ft)")
    parser.add_argument("--box", action="append", default=[], metavar="KEY=LO,HI",
                        help=f"another range of the draw box, KEY one of {', '.join(BOX)} (repeatable)")
    parser.add_argument("--figure", default=None, metavar="PNG",
                        help="also draw the classes on two slices of the draw box (x, h at y = 0; x, y at "
                             "--slice-height-ft) at --slice-speed-kt, --slice-gamma-deg and heading 0")
    parser.add_argument("--slice-speed-kt", type=float, default=200.0)
    parser.add_argument("--slice-gamma-deg", type=float, default=-8.0)
    parser.add_argument("--slice-height-ft", type=float, default=2000.0)
    args = parser.parse_args()
    dec_problem, dec = load(args.decomposition)
    six_problem, six = load(args.sixd)
    if six.terminal is None:
        raise SystemExit(f"{args.sixd}: its envelope has no terminal march ([envelope] gamma_state_below_ft)")
    top_ft = float(six.terminal.metadata["levels_ft"][-1])
    box = dict(BOX, x_ft=(args.x_min_ft, BOX["x_ft"][1]))
    box.update(box_range(text) for text in args.box)  # --box x_ft=... overrides --x-min-ft
    high_ft = top_ft - 5.0 if args.max_height_ft is None else min(args.max_height_ft, top_ft - 5.0)
    if not args.min_height_ft < high_ft:
        raise SystemExit(f"--min-height-ft {args.min_height_ft} is not below the highest height drawn "
                         f"({high_ft:.0f} ft: {args.sixd}'s terminal top less 5 ft, or --max-height-ft)")
    rng = np.random.default_rng(args.seed)
    states = draw(rng, args.states, box, args.min_height_ft, high_ft)
    t0 = time.perf_counter()
    m_dec = dec.margin(states)
    m_six = energy_read.reads(states, *envelope.energy_read_args(six))
    index = classes_of(m_dec, m_six)
    known = index >= 0
    states, m_dec, m_six, index = states[known], m_dec[known], m_six[known], index[known]
    in_dec, in_six = m_dec > 0.0, m_six > 0.0
    classes = {name: index == k for k, name in enumerate(CLASS_COLOURS)}
    policies = [(dec_problem, Policy(dec, dec_problem)), (six_problem, Policy(six, six_problem))]
    report = {}
    for name, mask in classes.items():
        idx = np.flatnonzero(mask)
        flown = idx[rng.permutation(len(idx))[:args.flights]]
        landed = landings(states[flown], policies, dec_problem.touchdown)
        # which half of the decomposition says outside: its fast margin (capped by the
        # flare limit) or its slow margin (Policy.parts)
        parts = np.array([policies[0][1].parts(s)[3:5] for s in states[flown]]).reshape(-1, 2)
        either = landed[:, 0] | landed[:, 1]
        entry = report[name] = {
            "states": int(len(idx)), "share": round(len(idx) / len(states), 4), "flown": int(len(flown)),
            "landed_with_decomposition_command": int(landed[:, 0].sum()),
            "landed_with_6d_command": int(landed[:, 1].sum()), "landed_with_either": int(either.sum()),
            "flown_with_decomposition_fast_margin_at_most_0": int((parts[:, 0] <= 0.0).sum()),
            "flown_with_decomposition_slow_margin_at_most_0": int((parts[:, 1] <= 0.0).sum()),
            "medians": medians(states[idx], m_dec[idx], m_six[idx])}
        print(f"{name:>20}: {entry['states']:5d} states; of {entry['flown']} flown, landed by the decomposition's "
              f"command {entry['landed_with_decomposition_command']}, by the 6-D value's "
              f"{entry['landed_with_6d_command']}, by either {entry['landed_with_either']}; the decomposition's "
              f"fast margin <= 0 at {entry['flown_with_decomposition_fast_margin_at_most_0']}, slow <= 0 at "
              f"{entry['flown_with_decomposition_slow_margin_at_most_0']}", flush=True)
    if args.figure:
        draw_figure(args.figure, dec, six, box, args.min_height_ft, high_ft, args.slice_speed_kt,
                    args.slice_gamma_deg, args.slice_height_ft)
        print(f"wrote {args.figure}", flush=True)
    said_inside = in_dec | in_six
    print(json.dumps({
        "benchmark": "terminal_6d_check", "decomposition": args.decomposition, "sixd": args.sixd,
        "terminal_top_ft": top_ft, "min_height_ft": args.min_height_ft, "max_height_ft": high_ft, "box": box, "seed": args.seed, "states_drawn": args.states,
        "states_on_both_grids": int(len(states)),
        "agree": round(float(np.mean(in_dec == in_six)), 4),
        "agree_where_either_says_inside": (round(float(np.mean((in_dec == in_six)[said_inside])), 4)
                                           if said_inside.any() else None),
        "classes": report, "seconds": round(time.perf_counter() - t0, 1)}))


if __name__ == "__main__":
    main()
