"""Which (h, V, gamma) states can still land? A brute-force search over a family of flare
policies on the point-mass model: the fast envelope's independent check.

Each policy tracks a sink-rate schedule sink(h) = s0 + h / tau (ft/s) with a first-order
flight-path response gamma' = k (gamma_cmd - gamma), gamma_cmd = -asin(sink / V), by
commanding the angle of attack that gives the needed lift (C_L inverted through the
tables, clipped to the control box); the wings are level. A state is "landable" when some
policy of the family reaches h = 0 with sink <= max_sink and V in the touchdown band
without leaving the flight domain (V, gamma limits, ceiling) on the way.

The family is a subset of the admissible controls, so the landable set is an inner
approximation of the true capture basin: every landable state must lie inside the
reach-avoid fast envelope, up to the grid's resolution. It says nothing about states it
cannot land (the envelope may be larger).
"""

import math

import numba as nb
import numpy as np

from testbed.atmosphere import gravity_fps2
from testbed.pointmass import alpha_for_lift, rk4_step

SINK_FLOOR_FPS = (2.0, 6.0, 12.0)  # s0 of the schedules
FLARE_TIME_S = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0)  # tau of the schedules
GAMMA_GAIN_PER_S = (0.5, 1.0, 2.0)  # k of the flight-path response


@nb.njit(cache=True)
def _lands(pm, h, v, gamma, s0, tau, k, limits, dt, t_max):
    """Fly one policy from (h, V, gamma); 1 if it touches down within the limits."""
    max_sink, v_td_lo, v_td_hi, v_lo, v_hi, g_lo, g_hi, ceiling, alpha_lo, alpha_hi = limits
    state = np.zeros(6)  # wings level, psi = 0: x and y do not enter
    t = 0.0
    while t < t_max:
        if v < v_lo or v > v_hi or gamma < g_lo or gamma > g_hi or h > ceiling:
            return 0
        sink = s0 + max(h, 0.0) / tau
        gamma_cmd = -math.asin(min(sink / v, 0.99))
        g = gravity_fps2(h + pm.runway_elevation_ft)
        lift = v * k * (gamma_cmd - gamma) + g * math.cos(gamma)
        alpha = alpha_for_lift(pm, h, v, lift, alpha_lo, alpha_hi)
        state[0], state[3], state[4] = h, v, gamma
        step = rk4_step(pm, state, alpha, 0.0, 0.0, 0.0, dt)
        h_new, v_new, gamma_new = step[0], step[3], step[4]
        if h_new <= 0.0:
            f = h / (h - h_new)  # interpolate to the crossing
            v_td = v + f * (v_new - v)
            g_td = gamma + f * (gamma_new - gamma)
            ok = -v_td * math.sin(g_td) <= max_sink and v_td_lo <= v_td <= v_td_hi
            return 1 if ok else 0
        h, v, gamma = h_new, v_new, gamma_new
        t += dt
    return 0


@nb.njit(cache=True, parallel=True)
def _search(pm, states, policies, limits, dt, t_max):
    """1 where some policy (row of policies) lands from the state (row of states)."""
    out = np.zeros(states.shape[0], dtype=np.int8)
    for i in nb.prange(states.shape[0]):
        for j in range(policies.shape[0]):
            if _lands(pm, states[i, 0], states[i, 1], states[i, 2], policies[j, 0], policies[j, 1],
                      policies[j, 2], limits, dt, t_max):
                out[i] = 1
                break
    return out


def policies():
    """(n, 3) array of the family's (s0 ft/s, tau s, k 1/s)."""
    return np.array([(s0, tau, k) for s0 in SINK_FLOOR_FPS for tau in FLARE_TIME_S for k in GAMMA_GAIN_PER_S])


def landable(pm, states, domain, touchdown, ceiling_ft, dt_s=0.05, t_max_s=400.0):
    """For states (n, 3) = (h ft, V ft/s, gamma rad): whether some policy of the family
    lands within the touchdown limits (bool array). pm: testbed.pointmass params; domain,
    touchdown: testbed.constraints FlightDomain and TouchdownLimits."""
    states = np.ascontiguousarray(states, dtype=np.float64)
    limits = (touchdown.max_sink_fps, touchdown.min_speed_fps, touchdown.max_speed_fps,
              domain.min_speed_fps, domain.max_speed_fps, domain.min_gamma_rad, domain.max_gamma_rad,
              float(ceiling_ft), domain.min_alpha_rad, domain.max_alpha_rad)
    return _search(pm, states, policies(), limits, float(dt_s), float(t_max_s)).astype(bool)
