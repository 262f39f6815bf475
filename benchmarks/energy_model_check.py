"""Does the energy-aware slow value (testbed.energy_slow) realise itself in its own model?
From the consistency starts (benchmarks/consistency.py's draw), fly the march's model:
at every stored level the plan (testbed.energy_read.read: gamma*, bank*, worst wind
corner) is held down to the next level below (energy_slow.descend's V and turn, the
corner's drift; below the terminal top, testbed.energy_terminal.descend's V, gamma and
turn toward gamma*). Counts landings in the box within the speed band and the touchdown sink.

    NUMBA_NUM_THREADS=1 python benchmarks/energy_model_check.py SCENARIO --starts 40
"""

import collections
import json
import math

import numpy as np

from testbed import envelope, energy_read, energy_slow, energy_terminal

from consistency import arguments, inside_starts, load  # benchmarks/, on the path of a script run from it


def fly_model(state, args):
    """(touchdown (x, y, V, sink, psi), slow margins at each level) of the model flight:
    above the terminal top gamma* held (energy_slow.descend), at or below it the terminal
    march's model from the state's own gamma toward gamma* (energy_terminal.descend)."""
    levels, t_levels = args[1], args[13]
    pm, limits = args[3], args[8]
    top = t_levels[-1] if len(t_levels) > 1 else -1.0
    s = np.array(state, dtype=np.float64)
    plan, margins = np.empty(4), []
    while s[0] > 1e-9:
        value, _on = energy_read.read(s, *args, plan)
        margins.append(-value)
        below = t_levels if s[0] <= top + 1e-9 else levels
        k = max(i for i in range(len(below)) if below[i] < s[0] - 1e-9 and below[i] >= 0.0)
        drop = s[0] - below[k]
        gamma, bank, wx, wy = plan
        if s[0] <= top + 1e-9:
            air = energy_terminal.band_air(pm, s[0], drop)
            g0 = energy_terminal.on_gamma_axis(s[4], args[14])
            ok, v_end, g_end, dpsi, t, track = energy_terminal.descend(pm, air, drop, s[3], g0, gamma, abs(bank),
                                                                       limits[0], limits[1], limits[2], limits[3])
        else:
            air = energy_slow.band_air(pm, s[0], drop)
            ok, v_end, dpsi, t = energy_slow.descend(pm, air, drop, s[3], gamma, abs(bank), limits[0], limits[1],
                                                     limits[2], limits[3])
            g_end, track = gamma, -drop / math.tan(gamma)
        if not ok:
            return None, margins
        x1, y1, p1 = energy_slow._arc(s[1], s[2], s[5], track, math.copysign(dpsi, bank) if bank else 0.0)
        s = np.array([below[k], x1 + wx * t, y1 + wy * t, v_end, g_end, p1])
    return (s[1], s[2], s[3], -s[3] * math.sin(s[4]), s[5]), margins


def main():
    a = arguments(__doc__).parse_args()
    scn, problem, env = load(a)
    args, t = envelope.energy_read_args(env), problem.touchdown
    outcomes, flown, drops = collections.Counter(), 0, []
    for start in inside_starts(scn, env, a):
        flown += 1
        td, margins = fly_model(start, args)
        drops.append(float(margins[0] - min(margins)))
        if td is None:
            outcomes["not admissible"] += 1
            continue
        x, y, v, sink, psi = td
        bad = [n for n, ok in (("x", abs(x) <= t.x_half_ft), ("y", abs(y) <= t.y_half_ft),
                                ("speed", t.min_speed_fps <= v <= t.max_speed_fps), ("sink rate", sink <= t.max_sink_fps),
                                ("psi", abs(psi) <= t.psi_half_rad)) if not ok]
        outcomes[",".join(bad) or "landed"] += 1
    print(json.dumps(dict(scenario=scn.name, starts=flown, model="energy march (held gamma per level)",
                          landed=outcomes["landed"], outcomes=dict(outcomes),
                          median_margin_loss=round(float(np.median(drops)), 3))))


if __name__ == "__main__":
    main()
