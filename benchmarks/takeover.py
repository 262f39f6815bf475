"""How the safety controller's margin behaves at take-over, from a campaign's MCAP logs: the
margin at each intervention start (a threshold monitor is only as good as the margin is
continuous: a margin that jumps past the threshold lets the controller take over already
outside) and the change of the margin between consecutive logged steps.

    python benchmarks/takeover.py runs/quickstart [--threshold 0.05]

Reads every runs/run-K.mcap of the campaign folder with the `mcap` reader (topics
/envelope and /events); prints one JSON object.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from mcap.reader import make_reader


def _read(path):
    """(margins at intervention starts, per-step margin drops) of one run's log."""
    starts, drops, previous = [], [], None
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(topics=["/envelope", "/events"]):
            data = json.loads(message.data)
            if channel.topic == "/events":
                if data["kind"] == "intervention_start" and data["detail"].get("margin") is not None:
                    starts.append(data["detail"]["margin"])
            elif "margin" in data:  # absent where the margin is unknown (off the grids)
                if previous is not None:
                    drops.append(previous - data["margin"])
                previous = data["margin"]
    return starts, drops


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("campaign", help="a campaign's output folder (holding runs/run-K.mcap)")
    parser.add_argument("--threshold", type=float, default=0.05, help="the controller's take-over margin")
    args = parser.parse_args()
    logs = sorted(Path(args.campaign, "runs").glob("run-*.mcap"))
    if not logs:
        sys.exit(f"{args.campaign}: no runs/run-*.mcap (was the campaign logged with mcap = true?)")
    starts, drops = [], []
    for path in logs:
        s, d = _read(path)
        starts += s
        drops += d
    starts, drops = np.array(starts), np.array(drops)
    quantiles = (0.5, 0.9, 0.99, 0.999)
    print(json.dumps({
        "campaign": str(args.campaign), "runs": len(logs), "take_overs": int(starts.size),
        "take_over_margin_median": round(float(np.median(starts)), 4) if starts.size else None,
        "take_overs_below_zero": int((starts < 0.0).sum()),
        "take_overs_below_threshold_by_more_than_0.05": int((starts < args.threshold - 0.05).sum()),
        "logged_steps": int(drops.size),
        "step_drop_quantiles": {str(q): round(float(np.quantile(drops, q)), 4) for q in quantiles} if drops.size else {},
        "step_drop_max": round(float(drops.max()), 4) if drops.size else None,
    }))


if __name__ == "__main__":
    main()
