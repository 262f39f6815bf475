"""How often the approach guidance lands alone (no envelope, no safety controller), in
JSBSim, from seeded near-nominal starts under steady winds.

    python benchmarks/approach_robustness.py [--starts N] [--seed S] [--json]

The starts: x uniform in [-40,000, -15,000] ft, on the 9 deg glide slope within +-400 ft,
y within +-1,000 ft, 230 to 260 kt, gamma -10 to -8.5 deg, heading within +-8 deg. Each
is flown under five steady winds (W_x, W_y) ft/s in the runway frame (negative W_x a
headwind): calm, (-15, 8), (-30, 12), a 15 ft/s tailwind and (-25, 20); the default
profile's 2-sigma bound along the runway is -18 to +2 ft/s at the ground, -24 to 0 at 1,000 ft. Per wind:
how many touch down within every limit, the failed limits counted, and the touchdown's
x, speed and sink rate ranges. Not a speed benchmark: a measure of the guidance, run
against another version of testbed with PYTHONPATH for its baseline. Prints one JSON
object as its last line.
"""

import argparse
import collections
import json
import math
import time

import numpy as np

from testbed.closedloop import fly
from testbed.constraints import TouchdownLimits
from testbed.geodesy import Runway
from testbed.guidance import Approach
from testbed.sim import RLVSim
from testbed.units import FPS_PER_KT
from testbed.vehicle import load_vehicle

WINDS_FPS = ((0.0, 0.0), (-15.0, 8.0), (-30.0, 12.0), (15.0, 0.0), (-25.0, 20.0))


def starts(n, seed):
    """n seeded near-nominal starts (h, x, y, V, gamma, psi) in ft, ft/s and rad."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        x = rng.uniform(-40000.0, -15000.0)
        h = -x * math.tan(math.radians(9.0)) + rng.uniform(-400.0, 400.0)
        out.append((h, x, rng.uniform(-1000.0, 1000.0), rng.uniform(230.0, 260.0) * FPS_PER_KT,
                    math.radians(rng.uniform(-10.0, -8.5)), math.radians(rng.uniform(-8.0, 8.0))))
    return out


def fly_wind(vehicle, runway, states, wind):
    """The figures of the approach flown from every state under one steady wind."""
    limits, outcomes, touchdowns = TouchdownLimits(), collections.Counter(), []
    for state in states:
        flight = fly(RLVSim(list(state), alpha0=math.radians(6.0), runway=runway, wind0=wind),
                     Approach.for_vehicle(vehicle, runway.elevation_ft))
        if flight.touchdown is None:
            outcomes["no touchdown"] += 1
            continue
        failed = [name for name, (_v, _l, ok) in limits.check(flight.touchdown).items() if not ok]
        outcomes[", ".join(failed) or "landed"] += 1
        touchdowns.append((flight.touchdown.x, flight.touchdown.V / FPS_PER_KT, flight.touchdown.sink_rate))
    td = np.array(touchdowns).reshape(-1, 3)
    return {"wind_fps": list(wind), "landed": outcomes.pop("landed", 0), "missed": dict(outcomes),
            "td_x_ft": [round(float(td[:, 0].min()), 1), round(float(td[:, 0].max()), 1)],
            "td_speed_kt": [round(float(td[:, 1].min()), 1), round(float(td[:, 1].max()), 1)],
            "td_sink_fps_max": round(float(td[:, 2].max()), 2)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=100)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--json", action="store_true", help="print only the JSON line")
    args = ap.parse_args()
    vehicle, runway, states = load_vehicle(), Runway(), starts(args.starts, args.seed)
    began, per_wind = time.perf_counter(), []
    for wind in WINDS_FPS:
        per_wind.append(fly_wind(vehicle, runway, states, wind))
        if not args.json:
            print(per_wind[-1], flush=True)
    print(json.dumps({"benchmark": "approach-robustness", "starts": args.starts, "seed": args.seed,
                      "landed": sum(w["landed"] for w in per_wind), "flights": args.starts * len(WINDS_FPS),
                      "per_wind": per_wind, "wall_s": round(time.perf_counter() - began, 1)}))


if __name__ == "__main__":
    main()
