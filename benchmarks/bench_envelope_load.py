"""Envelope loading: testbed.envelope.load (read, content hash checked, Envelope built)
against its floor, reading the file's arrays alone, side by side in one run.

    python benchmarks/bench_envelope_load.py [--scenario FILE] [--repeats R] [--json]

Each campaign worker loads the envelope once before its first run, so this is most of a
worker's start-up (benchmarks/bench_campaign.py's first row). The envelope comes from the
cache ($GLIDEBACK_CACHE; computed first if missing, not timed). The repeats alternate the
two, so that the page cache is equally warm for both. Medians in seconds; prints one JSON
object as its last line.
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
    load_s, read_s = [], []
    envelope.load(path)  # warm-up: imports, page cache
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        envelope.load(path)
        load_s.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        _read_arrays(path)
        read_s.append(time.perf_counter() - t0)
    result = {"benchmark": "envelope-load", "scenario": scn.name,
              "file_mb": round(Path(path).stat().st_size / 2**20, 1),
              "load_s_median": round(statistics.median(load_s), 3),
              "read_arrays_s_median": round(statistics.median(read_s), 3),
              "load_over_read": round(statistics.median(load_s) / statistics.median(read_s), 2),
              "repeats": args.repeats, "statistic": "median"}
    if not args.json:
        for k, v in result.items():
            print(f"{k:28s} {v}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
