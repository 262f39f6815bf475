"""The safety controller's lead prediction (testbed.safety.predict): its accuracy against a
fine reference and its cost, side by side with its baseline, the same scheme with RK4 steps
of the point mass (stop 33's) instead of midpoint steps.

    python benchmarks/prediction_accuracy.py [--states 2000] [--repeats 5] [--json]

Each scheme predicts the state lead_s = 0.6 s ahead from --states seeded random states,
attitudes, attitude rates and winds of the final approach; the reference is the same
prediction with 0.0005 s steps. Errors are the largest and the 99th percentile over the
states, per state variable; times are the median over --repeats of a compiled loop over
the states, in microseconds per prediction. Prints one JSON object as its last line.
"""

import argparse
import json
import math
import statistics
import time

import numba as nb
import numpy as np

from testbed.pointmass import held_controls, make_params, rk4_scalars
from testbed.safety import PREDICTION_STEP_S, attitude_step, predict
from testbed.units import FPS_PER_KT
from testbed.vehicle import load_vehicle

LEAD_S = 0.6


@nb.njit(cache=True)
def _predict_rk4(pm, state, alpha, alpha_rate, bank, bank_rate, alpha_cmd, bank_cmd, wx, wy, lead_s, loop, step_s):
    """safety.predict's scheme with RK4 steps of the point mass, of at most step_s: the
    baseline (PREDICTION_STEP_S), and with a tiny step the reference."""
    n = max(1, int(math.ceil(lead_s / step_s - 1e-9)))
    dt = lead_s / n
    h, x, y, V, gamma, psi = state[0], state[1], state[2], state[3], state[4], state[5]
    for _ in range(n):
        alpha, alpha_rate, bank, bank_rate, alpha_mid, bank_mid = attitude_step(
            alpha, alpha_rate, bank, bank_rate, alpha_cmd, bank_cmd, loop, dt)
        h, x, y, V, gamma, psi = rk4_scalars(pm, held_controls(pm, alpha_mid, bank_mid), h, x, y, V, gamma, psi, wx,
                                             wy, dt)
    out = np.empty(6)
    out[0], out[1], out[2], out[3], out[4], out[5] = h, x, y, V, gamma, psi
    return out


@nb.njit(cache=True)
def _time_loop(pm, states, attitudes, winds, loop, baseline):
    """Every state's prediction once (the shipped one, or the baseline); a sum, so that
    none is skipped."""
    acc = 0.0
    for i in range(states.shape[0]):
        a, ar, b, br = attitudes[i, 0], attitudes[i, 1], attitudes[i, 2], attitudes[i, 3]
        if baseline:
            out = _predict_rk4(pm, states[i], a, ar, b, br, a, b, winds[i, 0], winds[i, 1], LEAD_S, loop,
                               PREDICTION_STEP_S)
        else:
            out = predict(pm, states[i], a, ar, b, br, a, b, winds[i, 0], winds[i, 1], LEAD_S, loop)
        acc += out[4]
    return acc


def draws(n, seed=1):
    """n seeded states (h, x, y, V, gamma, psi), attitudes (alpha, alpha rate, bank, bank
    rate; rad, rad/s) and winds (ft/s) of the final approach."""
    rng = np.random.default_rng(seed)
    states = np.column_stack([rng.uniform(200.0, 3000.0, n), rng.uniform(-12000.0, -2000.0, n),
                              rng.uniform(-1500.0, 1500.0, n), rng.uniform(190.0, 240.0, n) * FPS_PER_KT,
                              np.radians(rng.uniform(-18.0, -2.0, n)), rng.uniform(-0.3, 0.3, n)])
    attitudes = np.column_stack([np.radians(rng.uniform(0.0, 20.0, n)), rng.uniform(-0.5, 0.5, n),
                                 np.radians(rng.uniform(-60.0, 60.0, n)), rng.uniform(-1.0, 1.0, n)])
    winds = np.column_stack([rng.uniform(-20.0, 20.0, n), rng.uniform(-10.0, 10.0, n)])
    return states, attitudes, winds


def errors(pm, loop, states, attitudes, winds):
    """{scheme: (n, 6) absolute errors against the 0.0005 s reference}, and "between":
    the two schemes' absolute differences."""
    out = {"midpoint": [], "rk4_baseline": [], "between": []}
    for s, (a, ar, b, br), (wx, wy) in zip(states, attitudes, winds):
        ref = _predict_rk4(pm, s, a, ar, b, br, a, b, wx, wy, LEAD_S, loop, 0.0005)
        mid = predict(pm, s, a, ar, b, br, a, b, wx, wy, LEAD_S, loop)
        rk4 = _predict_rk4(pm, s, a, ar, b, br, a, b, wx, wy, LEAD_S, loop, PREDICTION_STEP_S)
        out["midpoint"].append(np.abs(mid - ref))
        out["rk4_baseline"].append(np.abs(rk4 - ref))
        out["between"].append(np.abs(mid - rk4))
    return {k: np.array(v) for k, v in out.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true", help="print only the JSON line")
    args = ap.parse_args()
    vehicle = load_vehicle()
    pm, loop = make_params(vehicle), np.array(vehicle.attitude_loop, dtype=float)
    states, attitudes, winds = draws(args.states)
    result = {"benchmark": "prediction", "lead_s": LEAD_S, "step_s": PREDICTION_STEP_S, "states": args.states,
              "numba_threads": nb.get_num_threads(), "statistic": "median"}
    found = errors(pm, loop, states, attitudes, winds)
    between = found.pop("between").max(axis=0)
    result["max_difference_between_schemes"] = {"h_ft": between[0], "V_fps": between[3],
                                                "gamma_rad": between[4], "psi_rad": between[5]}
    for scheme, e in found.items():
        result[scheme] = {"max_abs_error": {"h_ft": e[:, 0].max(), "x_ft": e[:, 1].max(), "y_ft": e[:, 2].max(),
                                            "V_fps": e[:, 3].max(), "gamma_deg": math.degrees(e[:, 4].max()),
                                            "psi_deg": math.degrees(e[:, 5].max())},
                          "p99_gamma_deg": math.degrees(float(np.percentile(e[:, 4], 99)))}
    _time_loop(pm, states[:2], attitudes[:2], winds[:2], loop, False)
    _time_loop(pm, states[:2], attitudes[:2], winds[:2], loop, True)
    spent = {False: [], True: []}
    for _ in range(args.repeats):  # alternating, so that the machine's drifts fall on both
        for baseline in (False, True):
            t0 = time.perf_counter()
            _time_loop(pm, states, attitudes, winds, loop, baseline)
            spent[baseline].append((time.perf_counter() - t0) / args.states * 1e6)
    result["midpoint"]["us_per_prediction"] = statistics.median(spent[False])
    result["rk4_baseline"]["us_per_prediction"] = statistics.median(spent[True])
    if not args.json:
        print(json.dumps(result, indent=2))
    print(json.dumps(result))


if __name__ == "__main__":
    main()
