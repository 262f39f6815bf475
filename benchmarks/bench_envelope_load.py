"""Envelope loading: testbed.envelope.load (the arrays mapped, content hash checked,
Envelope built), the campaign worker's load of the file its parent verified (mapped, the
hash not checked again), and the baseline, np.load reading (copying) every array of the
file as envelope.load did until stop 25, side by side in one run.

    python benchmarks/bench_envelope_load.py [--scenario FILE] [--repeats R] [--json]

Each campaign worker loads the envelope once before its first run, so this was most of a
worker's start-up (benchmarks/bench_campaign.py's first row). The envelope comes from the
cache ($GLIDEBACK_CACHE; computed first if missing, not timed). The repeats alternate the
three, so that the page cache is equally warm for all. A mapped array's pages are read
when first touched, in the runs, so the first query costs a little more: what this does
not time. Medians in seconds; prints one JSON object as its last line.
"""

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

from testbed import envelope, scenario
from testbed.envelope import cache_dir

ROOT = Path(__file__).resolve().parents[1]


def _read_arrays(path):
    with np.load(path, allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "quickstart.toml"))
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--json", action="store_true", help="print only the JSON line")
    args = ap.parse_args()
    scn = scenario.load(args.scenario)
    problem = envelope.Problem.from_scenario(scn)
    _env, path, _loaded = envelope.compute_or_load(problem, cache_dir(), progress=lambda _m: None)
    times = {"load": [], "worker_load": [], "read_arrays": []}
    envelope.load(path)  # warm-up: imports, page cache
    for _ in range(args.repeats):
        for name, call in (("load", lambda: envelope.load(path)),
                           ("worker_load", lambda: envelope.load(path, verify=False)),
                           ("read_arrays", lambda: _read_arrays(path))):
            t0 = time.perf_counter()
            call()
            times[name].append(time.perf_counter() - t0)
    medians = {name: statistics.median(t) for name, t in times.items()}
    result = {"benchmark": "envelope-load", "scenario": scn.name,
              "file_mb": round(Path(path).stat().st_size / 2**20, 1),
              **{f"{name}_s_median": round(m, 4) for name, m in medians.items()},
              "load_over_read": round(medians["load"] / medians["read_arrays"], 3),
              "worker_load_over_read": round(medians["worker_load"] / medians["read_arrays"], 4),
              "repeats": args.repeats, "statistic": "median"}
    if not args.json:
        for k, v in result.items():
            print(f"{k:28s} {v}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
