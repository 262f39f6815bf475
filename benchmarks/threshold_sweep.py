"""The safety controller's threshold ([controller] margin) swept on careless-pilot.toml:
landings and the share of the flight the controller flies, per threshold, seed and wind.

    python benchmarks/threshold_sweep.py [--margins 0,0.02,0.03,0.05,0.08] [--seeds 11,12,13]
                                         [--workers 2] [--json]

Each campaign is careless-pilot.toml as shipped but for the threshold, the seed, the wind
mode (sampled, worst-case), logging (off) and its paired flights without the controller
(off: they do not depend on the threshold), flown by `run_campaign` into a temporary
folder: at every threshold the same starts, winds and pilot commands (a paired sweep).
About 25 s a campaign of 200 runs with 2 workers on this machine once the envelope is
cached. Not a speed benchmark: the measurement behind the default threshold (README, "The
safety controller"). Prints one JSON object as its last line.
"""

import argparse
import json
import re
import tempfile
from pathlib import Path

from testbed.campaign import run_campaign
from testbed.store import FILENAME, Store

SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "careless-pilot.toml"


def variant(text, margin, seed, wind):
    """careless-pilot.toml's text with the threshold, seed and wind mode set, logging and
    the flights without the controller off."""
    edits = ((r"(?m)^margin = 0\.05\nhysteresis = ", f"margin = {margin}\nhysteresis = "),  # [controller]'s
             (r"(?m)^seed = \d+$", f"seed = {seed}"),
             (r'(?m)^mode = "sampled"$', f'mode = "{wind}"'), (r"(?m)^mcap = true$", "mcap = false"),
             (r"(?m)^rerun = true$", "rerun = false"),
             (r"(?m)^compare_without = true$", "compare_without = false"))
    for pattern, line in edits:
        text, n = re.subn(pattern, line, text)
        if n != 1:
            raise SystemExit(f"{SCENARIO}: expected one line matching {pattern!r}")
    return text


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--margins", default="0,0.02,0.03,0.05,0.08")
    ap.add_argument("--seeds", default="11,12,13")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", action="store_true", help="print only the JSON line")
    args = ap.parse_args()
    text, results = SCENARIO.read_text(), []
    with tempfile.TemporaryDirectory() as folder:
        for margin in (float(m) for m in args.margins.split(",")):
            for seed in (int(s) for s in args.seeds.split(",")):
                for wind in ("sampled", "worst-case"):
                    path = Path(folder) / f"m{margin:g}-s{seed}-{wind}.toml"
                    path.write_text(variant(text, margin, seed, wind))
                    out = Path(folder) / path.stem
                    run_campaign(path, out, workers=args.workers, report=False, progress=lambda _line: None)
                    with Store.open(out / FILENAME) as store:
                        rows = store.rows()
                    misses = {}
                    for r in rows:
                        if not r["landed"]:
                            misses[r["reason"] or r["outcome"]] = misses.get(r["reason"] or r["outcome"], 0) + 1
                    results.append({"margin": margin, "seed": seed, "wind": wind, "runs": len(rows),
                                    "landed": sum(r["landed"] for r in rows), "misses": misses,
                                    "controller_share": round(sum(r["intervention_s"] for r in rows)
                                                              / sum(r["sim_s"] for r in rows), 3)})
                    if not args.json:
                        print(results[-1], flush=True)
    print(json.dumps({"benchmark": "threshold-sweep", "scenario": str(SCENARIO), "campaigns": results}))


if __name__ == "__main__":
    main()
