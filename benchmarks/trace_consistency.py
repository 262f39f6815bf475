"""Instrumented consistency check: the starts of benchmarks/consistency.py (same seed and
draw order), each flown with testbed.safety.Policy against its worst-case wind, logging
along the trajectory t (s), state, the fast margin (raw, flare cap), the slow margin, which
binds, the command, and where the combined margin first drops below 0 and first
decreases by more than a tolerance over one second.

    NUMBA_NUM_THREADS=1 python benchmarks/trace_consistency.py SCENARIO --starts 40 --out /tmp/trace.npz

Prints one JSON line per start (the summary) and a JSON total; --out saves the traces.
"""

import collections
import json
import math

import numpy as np

from testbed import envelope, queries
from testbed.pointmass import rk4_step
from testbed.safety import Policy

from consistency import arguments, inside_starts, load, outcome  # benchmarks/, on the path of a script run from it

COLUMNS = ("t_s", "h_ft", "x_ft", "y_ft", "V_fps", "gamma_rad", "psi_rad", "fast_raw", "flare", "m_fast", "m_slow",
           "margin", "alpha_rad", "bank_rad", "wx_fps", "wy_fps", "binding")  # binding 0 flare, 1 fast, 2 slow


def fly_logged(policy, env, problem, state, worst_wind=True, dt_s=0.05, t_max_s=400.0):
    """fly_point_mass with a log: (touchdown state or None, rows (n, len(COLUMNS))); None
    where the flight leaves the flight domain or the time runs out, as fly_point_mass's."""
    pm = problem.point_mass()
    flare_args = envelope.flare_limit(env.meta["flare"])
    s, t, rows = np.array(state, dtype=np.float64), 0.0, []
    g = np.empty(3)
    while s[0] > 0.0 and t < t_max_s:
        if not np.isfinite(s).all() or problem.domain.why_outside(s):
            return None, np.array(rows)
        alpha, bank, margin, m_f, m_s = policy.parts(s)
        wx, wy = policy.worst_wind(s) if worst_wind else (0.0, 0.0)
        fg = env.grid_state(s, gamma=True)[[0, 3, 4]]
        raw = -env.fast.value_and_gradient(fg, g)
        fl = queries.flare_margin(s, *flare_args)
        binding = 0 if (fl < raw and fl <= m_s) else (1 if m_f <= m_s else 2)
        rows.append([t, *s, raw, fl, m_f, m_s, margin, alpha, bank, wx, wy, binding])
        new = rk4_step(pm, s, alpha, bank, wx, wy, dt_s)
        if new[0] <= 0.0:
            return s + (new - s) * (s[0] / (s[0] - new[0])), np.array(rows)
        s, t = new, t + dt_s
    return None, np.array(rows)


def summarise(rows, dt_s=0.05, drop_tol=0.01):
    """Where the margin first goes below 0 and first drops by more than drop_tol over 1 s."""
    m = rows[:, COLUMNS.index("margin")]
    out = {}
    below = np.flatnonzero(m < 0.0)
    if below.size:
        i = int(below[0])
        out["first_negative"] = dict(t_s=round(rows[i, 0], 2), h_ft=round(rows[i, 1], 1), x_ft=round(rows[i, 2], 0),
                                     binding=["flare", "fast", "slow"][int(rows[i - 1 if i else 0, -1])],
                                     m_fast=round(rows[i, 9], 3), m_slow=round(rows[i, 10], 3))
    lag = int(round(1.0 / dt_s))
    if len(m) > lag:
        d = m[lag:] - m[:-lag]
        bad = np.flatnonzero(d < -drop_tol)
        if bad.size:
            i = int(bad[0])
            out["first_drop"] = dict(t_s=round(rows[i, 0], 2), h_ft=round(rows[i, 1], 1),
                                     binding=["flare", "fast", "slow"][int(rows[i, -1])], drop_per_s=round(float(d[i]), 3),
                                     m_fast=round(rows[i, 9], 3), m_slow=round(rows[i, 10], 3))
    b = rows[:, -1]
    out["share_binding"] = {name: round(float(np.mean(b == k)), 3) for k, name in enumerate(("flare", "fast", "slow"))}
    return out


def main():
    parser = arguments(__doc__)
    parser.add_argument("--calm", action="store_true")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    scn, problem, env = load(args)
    policy, totals, traces = Policy(env, problem), collections.Counter(), {}
    for flown, start in enumerate(inside_starts(scn, env, args)):
        td, rows = fly_logged(policy, env, problem, start, worst_wind=not args.calm)
        traces[f"run{flown}"] = rows
        summary = dict(run=flown, start=[round(float(v), 3) for v in start], **summarise(rows))
        if td is None:
            summary["outcome"] = "no touchdown"
        else:
            _h, x, y, v, gamma, psi = td
            summary["outcome"] = outcome(problem.touchdown, td)
            summary["touchdown"] = dict(x_ft=round(x, 0), y_ft=round(y, 0), V_kt=round(v / 1.68781, 1),
                                        sink_fps=round(-v * math.sin(gamma), 1), psi_deg=round(math.degrees(psi), 1))
        failed = summary["outcome"] != "landed"
        totals["failed" if failed else "landed"] += 1
        if failed and "first_negative" in summary:
            fn = summary["first_negative"]
            totals[f"failed: first negative while {fn['binding']} binds"] += 1
        if failed and "first_negative" not in summary:
            totals["failed: margin never negative"] += 1
        print(json.dumps(summary), flush=True)
    print(json.dumps(dict(totals=totals)))
    if args.out:
        np.savez(args.out, columns=np.array(COLUMNS), **traces)


if __name__ == "__main__":
    main()
