"""Campaign throughput: runs per second of the quickstart scenario with 1 and 2 workers
(scaling efficiency; every flight counts as a run: with [controller] compare_without, as
quickstart.toml has since stop 34, a run K and its flight without the controller are
two), and the share of the workers' wall time spent inside JSBSim's own
stepping (the sum of the rows' jsbsim_s over workers x campaign wall time, and over the
sum of the rows' wall_s).

    python benchmarks/bench_campaign.py [--json] [--runs N] [--repeats R] [--scenario FILE]

The envelope is computed or loaded from the cache first and not timed (nor is its
loading in each campaign). Each timed campaign runs in a fresh interpreter, as
`glideback campaign` does (so neither configuration inherits the other's warm state),
into a fresh folder, and its time runs from the start of flying to the last row: it
includes starting the worker processes (or, with 1 worker, warming up this process),
opening the rerun recording and writing the store, the MCAP logs and the recording, but
not the report. Also reported: the whole campaign command's time (the fresh interpreter's
start, imports and envelope loading included; command_s) and its ratio between 1 and 2
workers (command_speedup_2_vs_1: start-up work moved before the flying starts shortens the
timed window, not the command), the time to the first row (start-up), the campaign
process's own CPU time over the wall time (with 2 workers it shares the 2 cores with
them: storing rows, the progress bar, the rerun recording), and the machine's
own two-process speedup, measured between the campaigns of each repeat: a fixed
pure-Python loop timed inside one process and inside each of two at once (on a shared
virtual machine the second core is not always a whole one, and no campaign scales
better than that). Medians over the repeats, 1 and 2 workers and the baseline
interleaved. Targets: 2 workers at least 1.8 times the
throughput of 1; at least 60 % of the wall time inside JSBSim. Prints one JSON object as its last line.
"""

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from testbed import envelope, scenario
from testbed.campaign import run_campaign
from testbed.envelope import cache_dir
from testbed.store import FILENAME, TABLES, Store

ROOT = Path(__file__).resolve().parent.parent
TARGET_SPEEDUP, TARGET_JSBSIM = 1.8, 0.60


def scenario_copy(path, runs, folder):
    """The scenario text with [campaign] runs = runs, written into folder."""
    text = Path(path).read_text()
    if runs is not None:
        text, n = re.subn(r"(?m)^runs\s*=\s*\d+", f"runs = {runs}", text)
        if n != 1:
            raise SystemExit(f"{path}: cannot set the run count (expected one 'runs = N' line)")
    copy = Path(folder) / Path(path).name
    copy.write_text(text)
    return copy


def _one(path, workers, folder):
    """One campaign in a fresh interpreter (`_fly`): its figures."""
    out = Path(folder) / f"w{workers}-{time.monotonic_ns()}"
    began = time.perf_counter()
    proc = subprocess.run([sys.executable, __file__, "--fly", str(path), str(out), str(workers)],
                          capture_output=True, text=True)
    command_s = time.perf_counter() - began
    if proc.returncode:
        raise SystemExit(f"the campaign with {workers} worker(s) failed:\n{proc.stderr}")
    return {**json.loads(proc.stdout.splitlines()[-1]), "command_s": command_s}


BASELINE_LOOP = 15_000_000  # iterations of the baseline's loop: about 1 s on this machine


def _spin(n):
    """The baseline's work in one process: seconds for n iterations of a pure-Python loop."""
    began, total = time.perf_counter(), 0
    for i in range(n):
        total += i * i
    return time.perf_counter() - began


def machine_speedup():
    """Two copies of _spin at once against one, in spawned processes that are started
    before the clock: 2 x (one's seconds) / (the slower of the two's)."""
    from multiprocessing import get_context
    with get_context("spawn").Pool(2) as pool:
        pool.map(_spin, [1000, 1000])  # both started
        alone = pool.apply(_spin, (BASELINE_LOOP,))
        together = pool.map(_spin, [BASELINE_LOOP, BASELINE_LOOP])
    return 2.0 * alone / max(together)


def _fly(path, out, workers):
    """Fly the campaign in this process and print its figures as JSON."""
    marks = {}

    def progress(line):  # the flying starts after the line announcing it (the envelope is loaded by then)
        if line.startswith("campaign "):
            marks["flying"], marks["cpu"] = time.perf_counter(), time.process_time()
        elif line.startswith("["):
            marks.setdefault("first_row", time.perf_counter())

    run_campaign(path, out, workers=workers, report=False, progress=progress)
    elapsed, client_cpu = time.perf_counter() - marks["flying"], time.process_time() - marks["cpu"]
    with Store.open(Path(out) / FILENAME) as store:  # every flight: with [controller] compare_without, both tables
        rows = [row for table in TABLES for row in store.rows(table)]
    jsbsim, wall = sum(r["jsbsim_s"] for r in rows), sum(r["wall_s"] for r in rows)
    print(json.dumps({"runs_per_s": len(rows) / elapsed, "elapsed_s": elapsed,
                      "first_row_s": marks["first_row"] - marks["flying"],
                      "jsbsim_of_worker_wall": jsbsim / (workers * elapsed), "jsbsim_of_run_wall": jsbsim / wall,
                      "client_cpu_s": client_cpu}))


def main():
    if sys.argv[1:2] == ["--fly"]:
        return _fly(sys.argv[2], sys.argv[3], int(sys.argv[4]))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print only the JSON line")
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "quickstart.toml"))
    ap.add_argument("--runs", type=int, help="runs per campaign (default: the scenario's)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    say = (lambda *_a: None) if args.json else (lambda *a: print(*a, file=sys.stderr))
    scn = scenario.load(args.scenario)
    envelope.compute_or_load(envelope.Problem.from_scenario(scn), cache_dir(), progress=say)
    result = {"benchmark": "campaign", "scenario": scn.name, "cpu_count": os.cpu_count(),
              "load_average_1min_before": os.getloadavg()[0], "repeats": args.repeats}
    with tempfile.TemporaryDirectory() as folder:
        path = scenario_copy(args.scenario, args.runs, folder)
        result["runs"] = scenario.load(path).raw["campaign"]["runs"]
        runs, baseline = {1: [], 2: []}, []
        for i in range(args.repeats):  # interleaved, so that a change in the machine's load hits both
            for workers, trials in runs.items():
                trials.append(_one(path, workers, folder))
                say(f"{workers} worker(s), repeat {i + 1}: {trials[-1]}")
                baseline.append(machine_speedup())
                say(f"  machine's two-process speedup: {baseline[-1]:.2f}")
        for workers, trials in runs.items():
            result[f"workers_{workers}"] = {
                "runs_per_s": [round(t["runs_per_s"], 4) for t in trials],
                "runs_per_s_median": statistics.median(t["runs_per_s"] for t in trials),
                "first_row_s_median": statistics.median(t["first_row_s"] for t in trials),
                # the whole campaign process: start-up, imports, envelope loading, flying
                "command_s_median": statistics.median(t["command_s"] for t in trials),
                "jsbsim_fraction_of_worker_wall_median": statistics.median(t["jsbsim_of_worker_wall"] for t in trials),
                "jsbsim_fraction_of_run_wall_median": statistics.median(t["jsbsim_of_run_wall"] for t in trials),
                # the campaign process's own CPU (store, progress, rerun recording; with 1
                # worker also the flying) over the wall time
                "client_cpu_of_wall_median": statistics.median(t["client_cpu_s"] / t["elapsed_s"] for t in trials)}
    speedup = result["workers_2"]["runs_per_s_median"] / result["workers_1"]["runs_per_s_median"]
    # the whole command's, start-up included: work moved between the flying window and
    # the start-up changes speedup_2_vs_1 but not this one
    command_speedup = result["workers_1"]["command_s_median"] / result["workers_2"]["command_s_median"]
    result.update(speedup_2_vs_1=speedup, scaling_efficiency=speedup / 2, command_speedup_2_vs_1=command_speedup,
                  machine_speedup_2_vs_1=[round(b, 3) for b in baseline],
                  machine_speedup_2_vs_1_median=statistics.median(baseline),
                  load_average_1min_after=os.getloadavg()[0],
                  targets={"speedup_2_vs_1": TARGET_SPEEDUP, "jsbsim_fraction": TARGET_JSBSIM},
                  meets_speedup=speedup >= TARGET_SPEEDUP,
                  meets_jsbsim_fraction=result["workers_1"]["jsbsim_fraction_of_worker_wall_median"] >= TARGET_JSBSIM)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
