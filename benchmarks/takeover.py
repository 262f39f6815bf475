"""How the safety controller's margin behaves at take-over, from a campaign's MCAP logs: the
margin at each intervention start (a threshold monitor is only as good as the margin is
continuous: a margin that jumps past the threshold lets the controller take over already
outside), the change of the margin between consecutive logged steps, and how far the
margin falls within --window-s seconds (default 1.2: the attitude loop's time to swing
alpha across its box at its 1 rad/s^2 limit) from the instants the nominal guidance flies
with the margin within 0.1 above the threshold: what the threshold must cover if the
controller's command is to act before the margin is gone.

    python benchmarks/takeover.py runs/quickstart [--threshold 0.05] [--window-s 1.2]

Reads every runs/run-K.mcap of the campaign folder with the `mcap` reader (topics
/envelope and /events); prints one JSON object.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from mcap.reader import make_reader


def _read(path, threshold, window_s):
    """(margins at intervention starts, per-step margin drops, margin drops over window_s
    from the instants the nominal flies with the margin in (threshold, threshold + 0.1])
    of one run's log."""
    starts, drops, previous = [], [], None
    times, margins, nominal = [], [], {}
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(topics=["/envelope", "/events", "/command"]):
            data = json.loads(message.data)
            if channel.topic == "/events":
                if data["kind"] == "intervention_start" and data["detail"].get("margin") is not None:
                    starts.append(data["detail"]["margin"])
            elif channel.topic == "/command":
                nominal[round(data["t"], 6)] = not data["intervening"]
            elif "margin" in data:  # absent where the margin is unknown (off the grids)
                if previous is not None:
                    drops.append(previous - data["margin"])
                previous = data["margin"]
                times.append(data["t"])
                margins.append(data["margin"])
    times, margins = np.array(times), np.array(margins)
    window = []
    for i, (t, m) in enumerate(zip(times, margins)):
        if threshold < m <= threshold + 0.1 and nominal.get(round(t, 6), False):
            j = np.searchsorted(times, t + window_s - 1e-9)
            if j < times.size:
                window.append(m - margins[i:j + 1].min())
    return starts, drops, window


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("campaign", help="a campaign's output folder (holding runs/run-K.mcap)")
    parser.add_argument("--threshold", type=float, default=0.05, help="the controller's take-over margin")
    parser.add_argument("--window-s", type=float, default=1.2, help="the look-ahead of the window drops (s)")
    args = parser.parse_args()
    logs = sorted(Path(args.campaign, "runs").glob("run-*.mcap"))
    if not logs:
        sys.exit(f"{args.campaign}: no runs/run-*.mcap (was the campaign logged with mcap = true?)")
    starts, drops, windows = [], [], []
    for path in logs:
        s, d, w = _read(path, args.threshold, args.window_s)
        starts += s
        drops += d
        windows += w
    starts, drops, windows = np.array(starts), np.array(drops), np.array(windows)
    quantiles = (0.5, 0.9, 0.99, 0.999)
    print(json.dumps({
        "campaign": str(args.campaign), "runs": len(logs), "take_overs": int(starts.size),
        "take_over_margin_median": round(float(np.median(starts)), 4) if starts.size else None,
        "take_overs_below_zero": int((starts < 0.0).sum()),
        "take_overs_below_threshold_by_more_than_0.05": int((starts < args.threshold - 0.05).sum()),
        "logged_steps": int(drops.size),
        "step_drop_quantiles": {str(q): round(float(np.quantile(drops, q)), 4) for q in quantiles} if drops.size else {},
        "step_drop_max": round(float(drops.max()), 4) if drops.size else None,
        "window_s": args.window_s, "windows": int(windows.size),
        "window_drop_quantiles": ({str(q): round(float(np.quantile(windows, q)), 4) for q in quantiles}
                                  if windows.size else {}),
        "windows_dropping_more_than_threshold": int((windows > args.threshold).sum()),
    }))


if __name__ == "__main__":
    main()
