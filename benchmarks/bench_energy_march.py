"""The energy-aware slow march (testbed.envelope.slow_by_height_speed): its pruned search
against the exhaustive one, side by side in one run, on the same fast value function.

    python benchmarks/bench_energy_march.py [--scenario FILE] [--repeats N] [--json]

The scenario must set [envelope] slow_speed_axis = true (default: the coarse test grid,
scenarios/coarse-test-energy.toml, about a minute per march; quickstart.toml takes
minutes). Its fast value function comes from the envelope cache ($GLIDEBACK_CACHE; the
first run computes the envelope). Each march is timed --repeats times after a first,
untimed one (numba compilation); medians. The two marches must give the same values:
the largest absolute difference is reported, and the run fails if it is not 0. Both run
without the terminal bands (gamma_state_below_ft = 0: the pruning is the 4-D search's);
where the scenario sets gamma_state_below_ft, the march with them (testbed.energy_terminal,
always pruned) is timed too, beside the pruned 4-D march: its cost. Prints one JSON
object as its last line.
"""

import argparse
import dataclasses
import json
import os
import resource
import statistics
import time

import numba as nb
import numpy as np

from testbed import envelope, scenario


def timed_march(problem, fast, prune, repeats):
    """(median seconds, value function) of slow_by_height_speed over repeats timed runs."""
    times, slow = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        slow, _terminal = envelope.slow_by_height_speed(problem, fast, progress=lambda _m: None, prune=prune)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), slow


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="scenarios/coarse-test-energy.toml")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", action="store_true", help="print only the JSON line")
    args = parser.parse_args()
    scn = scenario.load(args.scenario)
    problem = envelope.Problem.from_scenario(scn)
    if not problem.spec.get("slow_speed_axis", False):
        raise SystemExit(f"{args.scenario}: [envelope] slow_speed_axis must be true for this benchmark")
    say = (lambda _m: None) if args.json else print
    env, _path, _loaded = envelope.compute_or_load(problem, envelope.cache_dir(), progress=say)
    top_ft = float(problem.spec.get("gamma_state_below_ft", 0.0))
    with_terminal = problem
    problem = dataclasses.replace(problem, spec=dict(problem.spec, gamma_state_below_ft=0.0))
    t0 = time.perf_counter()
    envelope.slow_by_height_speed(problem, env.fast, progress=lambda _m: None, prune=True)
    envelope.slow_by_height_speed(problem, env.fast, progress=lambda _m: None, prune=False)
    compile_s = time.perf_counter() - t0
    say("timing the exhaustive march ...")
    exhaustive_s, exhaustive = timed_march(problem, env.fast, False, args.repeats)
    say("timing the pruned march ...")
    pruned_s, pruned = timed_march(problem, env.fast, True, args.repeats)
    difference = float(np.max(np.abs(exhaustive.values.astype(np.float64) - pruned.values)))
    terminal = {}
    if top_ft > 0.0:
        say(f"timing the march with gamma a state below {top_ft:g} ft ...")
        envelope.slow_by_height_speed(with_terminal, env.fast, progress=lambda _m: None, prune=True)  # compile
        terminal_s, _slow = timed_march(with_terminal, env.fast, True, args.repeats)
        terminal = dict(gamma_state_below_ft=top_ft, with_terminal_seconds=round(terminal_s, 2),
                        terminal_extra_seconds=round(terminal_s - pruned_s, 2))
    nodes = int(np.prod(pruned.values.shape[1:]))
    result = dict(case="energy-march", scenario=scn.name, grid=list(pruned.values.shape), bands=pruned.metadata["steps"],
                  exhaustive_seconds=round(exhaustive_s, 2), seconds=round(pruned_s, 2),
                  speedup=round(exhaustive_s / pruned_s, 2), compile_seconds=round(compile_s, 1),
                  steps=pruned.metadata["steps"],
                  point_updates_per_second=round(nodes * pruned.metadata["steps"] / pruned_s),
                  peak_rss_mb=round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
                  max_abs_difference=difference, numba_threads=nb.get_num_threads(),
                  cpus=os.cpu_count(), repeats=args.repeats, statistic="median", **terminal)
    if not args.json:
        for k, v in result.items():
            print(f"{k:28s} {v}")
    print(json.dumps(result))
    if difference != 0.0:
        raise SystemExit(f"the pruned march differs from the exhaustive one by {difference}")


if __name__ == "__main__":
    main()
