"""The envelope's consistency check at scale: the point-mass model flown from random
starts inside the envelope (the scenario's initial box, margin above --margin) with the
envelope's own command (testbed.safety.Policy), against its worst-case wind or in calm
air; how many land within every limit, and what the others break.

    NUMBA_NUM_THREADS=1 python benchmarks/consistency.py scenarios/quickstart.toml --starts 40 [--calm]

Prints one JSON object.
"""

import argparse
import collections
import json
import math

import numpy as np

from testbed import envelope, initial, scenario
from testbed.safety import Policy, fly_point_mass
from testbed.sim import Touchdown

def arguments(doc):
    """The arguments the consistency benchmarks share (their draw of starts depends on
    them alone): the scenario, --starts, --margin, --seed, --cache."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("scenario")
    parser.add_argument("--starts", type=int, default=40)
    parser.add_argument("--margin", type=float, default=0.02)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--cache", default=None, help="envelope cache folder (default: the glideback cache)")
    return parser


def load(args):
    """(scenario, problem, envelope) of the arguments, the envelope computed or loaded."""
    scn = scenario.load(args.scenario)
    problem = envelope.Problem.from_scenario(scn)
    env, _path, _loaded = envelope.compute_or_load(problem, args.cache or envelope.cache_dir(),
                                                   progress=lambda _m: None)
    return scn, problem, env


def inside_starts(scn, env, args):
    """The --starts states (6,) drawn uniformly in the scenario's initial box from --seed,
    in draw order, keeping those with a margin above --margin."""
    (lo, hi), rng, kept = initial.box(scn), np.random.default_rng(args.seed), 0
    while kept < args.starts:
        start = rng.uniform(lo, hi)
        if env.margin(start) > args.margin:
            kept += 1
            yield start


def outcome(limits, td):
    """"landed", or the touchdown limits the point-mass touchdown td (h, x, y, V, gamma,
    psi) breaks, comma-separated."""
    _h, x, y, v, gamma, psi = td
    checks = limits.check(Touchdown(0.0, x, y, v, gamma, psi, -v * math.sin(gamma), "main"))
    return ",".join(name for name, (_value, _limit, ok) in checks.items() if not ok) or "landed"


def main():
    parser = arguments(__doc__)
    parser.add_argument("--calm", action="store_true")
    args = parser.parse_args()
    scn, problem, env = load(args)
    policy, outcomes, flown = Policy(env, problem), collections.Counter(), 0
    for start in inside_starts(scn, env, args):
        flown += 1
        td, _worst, end = fly_point_mass(policy, problem, start, worst_wind=not args.calm)
        outcomes[end.split(":")[0] if end else outcome(problem.touchdown, td)] += 1
    print(json.dumps(dict(scenario=scn.name, starts=flown, wind="calm" if args.calm else "worst-case",
                          landed=outcomes["landed"], outcomes=dict(outcomes))))


if __name__ == "__main__":
    main()
