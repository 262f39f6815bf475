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

def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario")
    parser.add_argument("--starts", type=int, default=40)
    parser.add_argument("--margin", type=float, default=0.02)
    parser.add_argument("--calm", action="store_true")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--cache", default=None, help="envelope cache folder (default: the glideback cache)")
    args = parser.parse_args()
    scn = scenario.load(args.scenario)
    problem = envelope.Problem.from_scenario(scn)
    from testbed.envelope import cache_dir
    env, _path, _loaded = envelope.compute_or_load(problem, args.cache or cache_dir(), progress=lambda _m: None)
    policy, (lo, hi), limits = Policy(env, problem), initial.box(scn), problem.touchdown
    rng = np.random.default_rng(args.seed)
    outcomes = collections.Counter()
    flown = 0
    while flown < args.starts:
        start = rng.uniform(lo, hi)
        if not env.margin(start) > args.margin:
            continue
        flown += 1
        td, _worst = fly_point_mass(policy, problem, start, worst_wind=not args.calm)
        if td is None:
            outcomes["no touchdown"] += 1
            continue
        _h, x, y, v, gamma, psi = td
        checks = limits.check(Touchdown(0.0, x, y, v, gamma, psi, -v * math.sin(gamma), "main"))
        outcomes[",".join(name for name, (_value, _limit, ok) in checks.items() if not ok) or "landed"] += 1
    print(json.dumps(dict(scenario=scn.name, starts=flown, wind="calm" if args.calm else "worst-case",
                          landed=outcomes["landed"], outcomes=dict(outcomes))))


if __name__ == "__main__":
    main()
