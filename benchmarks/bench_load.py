"""Load: a long campaign with local worker processes, watched for memory and file
descriptors (issue 7: memory flat, no descriptor growth over 2,000 runs).

    python benchmarks/bench_load.py [--runs N] [--workers W] [--every K] [--scenario FILE] [--keep DIR]

Flies N runs (default 2000) of the scenario (default quickstart, its [campaign] runs
replaced; with [controller] compare_without, as quickstart.toml has since stop 34, each
run twice, with the controller and without it: 2N flights) with W workers (default 2)
into a fresh folder. Each time K more rows are
stored (default 100), and after the last, it reads from /proc, for the client (this
process) and for each worker (the client's children started by multiprocessing's spawn,
not its resource tracker): peak RSS (VmHWM), RSS (VmRSS), both in MB, and the open file
descriptors (entries of /proc/PID/fd). The worker pids are checked after every run; a
pid that appears after the first sample is a replaced worker and is reported. The
campaign runs in this process, so the client figures include the results store and the
rerun recording of every run. Prints one JSON object as its last line.
"""

import argparse
import json
import os
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

from bench_campaign import scenario_copy

from testbed import envelope, scenario
from testbed.campaign import run_campaign
from testbed.envelope import cache_dir
from testbed.store import FILENAME, LOG_FOLDERS, TABLES, Store

ROOT = Path(__file__).resolve().parent.parent
_STORED = re.compile(r"\] (\d+)/\d+ (?:runs|flights)")


def _status(pid):
    """(peak RSS MB, RSS MB, open descriptors) of a process, or None once it is gone."""
    try:
        fields = dict(line.split(":", 1) for line in Path(f"/proc/{pid}/status").read_text().splitlines())
        fds = len(os.listdir(f"/proc/{pid}/fd"))
    except (OSError, ValueError):
        return None
    hwm_kb, rss_kb = (int(fields[key].split()[0]) for key in ("VmHWM", "VmRSS"))
    return round(hwm_kb / 1024, 1), round(rss_kb / 1024, 1), fds


def _workers():
    """The pids of this process's spawned worker children."""
    pids = []
    for task in Path(f"/proc/{os.getpid()}/task").iterdir():
        try:
            pids += [int(p) for p in (task / "children").read_text().split()]
        except OSError:
            continue
    found = []
    for pid in pids:
        try:
            if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes():
                found.append(pid)
        except OSError:
            continue
    return sorted(found)


class _Watch:
    """The progress callback: samples every `every` stored runs, checks pids every run."""

    def __init__(self, every, runs):
        self.every, self.runs = every, runs
        self.samples, self.pids, self.first_pids = [], set(), None
        self.t0 = None

    def __call__(self, line):
        if line.startswith("campaign "):
            self.t0 = time.perf_counter()
        match = _STORED.search(line)
        if not match:
            return
        stored = int(match.group(1))
        workers = _workers()
        self.pids.update(workers)
        if stored % self.every == 0 or stored == self.runs:
            if self.first_pids is None:
                self.first_pids = set(workers)
            self.samples.append({"stored": stored, "elapsed_s": round(time.perf_counter() - self.t0, 1),
                                 "client": _status(os.getpid()),
                                 "workers": {str(pid): _status(pid) for pid in workers}})
            print(f"{stored} runs: {self.samples[-1]}", file=sys.stderr, flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "quickstart.toml"))
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--every", type=int, default=100, help="sample every this many stored runs")
    ap.add_argument("--keep", help="fly into this folder and keep it (default: a temporary folder, removed)")
    args = ap.parse_args()
    scn = scenario.load(args.scenario)
    envelope.compute_or_load(envelope.Problem.from_scenario(scn), cache_dir(), progress=lambda _m: None)
    result = {"benchmark": "load", "scenario": scn.name, "runs": args.runs, "workers": args.workers,
              "cpu_count": os.cpu_count(), "load_average_1min_before": os.getloadavg()[0]}
    folder = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="glideback-load-"))
    folder.mkdir(parents=True, exist_ok=True)
    try:
        path = scenario_copy(args.scenario, args.runs, folder)
        watch = _Watch(args.every, args.runs)
        run = run_campaign(path, folder / "campaign", workers=args.workers, report=False, progress=watch)
        elapsed = time.perf_counter() - watch.t0
        with Store.open(folder / "campaign" / FILENAME) as store:  # every flight, in both tables
            rows = [row for table in TABLES for row in store.rows(table)]
        first, last = watch.samples[0], watch.samples[-1]
        result.update(
            stored=run.stored, rows=len(rows), errors=sum(r["outcome"] == "error" for r in rows),
            elapsed_s=round(elapsed, 1), runs_per_s=round(len(rows) / elapsed, 2),
            first_sample=first, last_sample=last, samples=watch.samples,
            worker_pids_seen=len(watch.pids), workers_replaced=len(watch.pids - watch.first_pids),
            rrd_mb=round(sum(p.stat().st_size for p in (folder / "campaign").glob("*.rrd")) / 1e6, 1),
            mcap_mb=round(sum(p.stat().st_size for logs in LOG_FOLDERS.values() if (folder / "campaign" / logs).is_dir()
                              for p in (folder / "campaign" / logs).iterdir()) / 1e6, 1),
            load_average_1min_after=os.getloadavg()[0])
    finally:
        if not args.keep:
            shutil.rmtree(folder, ignore_errors=True)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
