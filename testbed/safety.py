"""The least-restrictive safety controller over an envelope (testbed.envelope).

The nominal guidance flies while the state's margin (Envelope.margin: dimensionless,
positive inside) is above `margin`; once it is not, the controller takes over with the
envelope's optimal alpha and bank, and hands back only when the margin exceeds
`margin + hysteresis`, so a margin hovering at the threshold does not toggle it. Off the
value functions' grids the value is unknown: the margin is NaN and the controller takes
over (its command is computed at the state clamped onto the grids). Each intervention is
recorded as (t_start_s, t_end_s), t_end_s None while it lasts.

How the command is formed (angles in rad; "optimal" maximises the rate of the margin,
i.e. the control side of the HJ game, on either sign convention: reach-avoid envelopes
are {V <= 0} with the control minimising V, the paper's {V >= 0} with it maximising):

- source "6d": alpha and bank maximise d(margin)/dt of the 6D value at the state, with the
  exact aero model (L, D at the state's h, V) over the candidate alphas (the table
  breakpoints: exact for the tabulated model) and the closed-form bank of
  testbed.rlv_systems; only the V, gamma, psi costates enter, none stretched.
- source "decomposition", with m_f the fast margin at (h, V, gamma) capped by the flare
  limit (reach-avoid envelopes, testbed.queries.flare_margin) and m_s the slow margin at
  (h, x, y, psi) (read along the flight path for reach-avoid envelopes, testbed.queries),
  the margin being min(m_f, m_s):
  * where the flare limit binds: alpha at its maximum, wings level (the hardest pull-up);
  * where the fast margin binds (m_f <= m_s), the fast problem's exact optimum: its
    optimal alpha (FastRLV.optimal_control, exact aero at the state: the fast problem owns
    the energy and the flare) and its optimal |mu| (mu_max where it wants less vertical
    lift, else wings level), on the side the slow value's psi costate asks for (with a
    zero costate, the side that turns towards psi = 0);
  * where the slow margin binds, the slow plan (V*, gamma*, psi_dot*):
    testbed.queries.slow_plan for reach-avoid envelopes (the pseudo-control whose arc
    down to the stored level below ends lowest in the stored value), SlowRLV.optimal_control
    on the slow gradient for the paper's. It is flown as a cascade: the bank is the
    coordinated turn psi_dot* asks for, atan(|psi_dot*| V / g) (at most mu_max), on its
    side; alpha gives the lift that brings gamma to gamma* at GAMMA_GAIN_PER_S,
    (V k (gamma* - gamma) + g cos(gamma)) / cos(mu), through the C_L table, clipped to the
    control box. The fast margin is the larger one there, so it has room for the plan.
  The slow plan, the one costly part (a lookup per pseudo-control and turn side), is
  computed only where the slow margin binds.
- source "decomposition" with an energy-aware slow value (envelope key slow_speed_axis,
  testbed.energy_slow): the slow margin and its plan (gamma*, signed bank mu*, worst wind
  corner) come from one reading (testbed.energy_read.read: the march's own step, its
  descents interpolated from the envelope's table, testbed.descent_table); the
  flare rule is as above, the fast optimum flies only where the fast margin is at most
  min(slow margin, FAST_PRIORITY_MARGIN), else the plan: bank mu*, and the lift that
  brings gamma to gamma* at GAMMA_GAIN_PER_S. worst_wind is the plan's worst corner.

`worst_wind` is the wind of the envelope's bound at the state's h (problem.wind_box:
mean +/- wind_bound_sigmas sigma, linear in altitude) that most reduces the margin: the
corner of the box against the slow (or 6D) value's x and y costates.

Speed: the systems and every array are built once in the constructor; an evaluation is
one call of a compiled function (stretch maps, value and gradient lookups, both optimal
controls and the combination), with no numpy allocation on the Python side. With the
lead, a decision evaluates the present margin in full (it is logged) and asks of the
predicted and look-ahead states only whether their margin is above the threshold; the
predicted state's command is evaluated only where the controller flies. On an
energy-aware envelope the whole decision is one compiled call (_decide_energy: numba's
dispatch over the envelope's arrays costs about 5 us a call, and since stop 31 the
decision's and the Policy's kernels are called straight after their first call, without
it: _direct; the small _worst_wind and the 6D path's calls still go through it), its "above the threshold?"
readings stop at the first pseudo-control that proves it (Policy.margin_exceeds and
Envelope.margin_exceeds make the same test of one state), the predicted state is read in
full at once while the controller flies (it most often flies on), and the present,
predicted and look-ahead readings each keep their own plan buffer, so each starts from
the pseudo-control that was best at its own state one decision before
(energy_read.read's warm start: the same values and plans, less work). On a V-free
decomposition the decision with the lead is one compiled call too (_decide_decomposition:
its "above the threshold?" tests read the margins alone, _decomposition_margins), and the
worst wind reads the slow gradient without forming the command.
"""

import math

import numba as nb
import numpy as np

from testbed.envelope import pseudo_controls
from testbed.pointmass import alpha_for_lift, held_controls, lift_drag_gravity, midpoint_scalars, rk4_held, rk4_step
from testbed.queries import flare_margin, lookup, lookup_args, slow_plan, slow_value, stretch
from testbed.rlv_systems import FastRLV, SlowRLV, _bank_best, _fast_optimal_control, _slow_optimal_control, candidate_alphas
from testbed.stretch import to_physical
from testbed.winds import wind_bound
from testbed.energy_read import margin_one
from testbed.energy_read import read as energy_read
# GAMMA_GAIN_PER_S (1/s): how fast the controller brings gamma to the slow problem's
# gamma*; defined with the terminal march (testbed.energy_terminal), which models this law
from testbed.energy_terminal import GAMMA_GAIN_PER_S

SOURCES = ("decomposition", "6d")
# energy-aware slow value (testbed.energy_slow): its plan already keeps the touchdown
# speed and sink (the march's target and last band), so the fast problem's command takes
# over only where the fast margin itself nears this threshold (or the flare binds)
FAST_PRIORITY_MARGIN = 0.05


def _mode(vf):
    """The system control mode that solved vf: "max" for a {V >= 0} set, else "min"."""
    return "max" if vf.metadata["set"] == "V >= 0" else "min"


@nb.njit(cache=True)
def _toward_runway_heading(psi):
    """+1 or -1: the turn side that brings psi (rad) towards 0 the short way."""
    wrapped = psi - 2.0 * math.pi * math.floor((psi + math.pi) / (2.0 * math.pi))
    return -1.0 if wrapped > 0.0 else 1.0


@nb.njit(cache=True)
def _decomposition_margins(state, fast_vf, slow_vf, pm, maps, signs, slow_read, alpha_hi, work):
    """(margin, fast margin, slow margin, flare binds) of the combination rule of the module
    docstring, without the command: the margin min(m_f, m_s) (NaN off the grids), the
    fast margin m_f capped by the flare limit on reach-avoid envelopes (its alpha at
    alpha_hi rad), and whether that limit binds (below both). Arguments as _decomposition's;
    work receives the fast and slow grid points and gradients."""
    xf, gf, xs, gs = work[0:3], work[3:6], work[6:10], work[10:14]
    h = stretch(state[0], maps[0], 0.0)
    xf[0], xf[1], xf[2] = stretch(state[0], maps[5], 0.0), state[3], stretch(state[4], maps[3], maps[4])
    vf, on_fast = lookup(fast_vf, xf, gf)
    if slow_read[0]:
        vs, on_slow = slow_value(state, slow_vf, slow_read[1], maps[:3], slow_read[2], slow_read[3], xs, gs, work[19:43])
    else:
        xs[0], xs[1], xs[2], xs[3] = h, stretch(state[1], maps[1], 0.0), stretch(state[2], maps[2], 0.0), state[5]
        vs, on_slow = lookup(slow_vf, xs, gs)
    m_f, m_s = signs[0] * vf, signs[1] * vs
    flare_binds = False
    if slow_read[0]:  # reach-avoid: the flare limit caps the fast margin
        m_flare = flare_margin(state, pm, alpha_hi, slow_read[4])
        if m_flare < m_f:
            m_f = m_flare
            flare_binds = m_flare <= m_s
    return (min(m_f, m_s) if on_fast and on_slow else np.nan), m_f, m_s, flare_binds


@nb.njit(cache=True)
def _decomposition_worst_wind(state, fast_vf, slow_vf, pm, maps, signs, slow_read, alpha_hi, work, altitude_ft, bounds):
    """(W_x, W_y) ft/s: _worst_wind against the slow value's x and y costates at the state
    (_decomposition_margins' gradient, the one _decomposition leaves), without the
    command; work as _decomposition's."""
    _decomposition_margins(state, fast_vf, slow_vf, pm, maps, signs, slow_read, alpha_hi, work)
    return _worst_wind(state[0], work[11], work[12], signs[1], altitude_ft, bounds)


@nb.njit(cache=True)
def _decomposition(state, fast_vf, slow_vf, fast_params, slow_params, pm, maps, signs, slow_read, work):
    """(alpha rad, bank rad, margin, fast margin, slow margin) of the combination rule of the
    module docstring. maps = [s_h, s_x, s_y, s_gamma, c_gamma, fast s_h] (testbed.stretch); signs =
    [fast, slow] (+1 where the set is V >= 0); slow_read = (by height?, levels_ft, wind
    altitude_ft, wind bounds, max sink ft/s) for testbed.queries (reach-avoid); work:
    float64 scratch of at least 43."""
    xf, gf, xs, gs, uf, us = work[0:3], work[3:6], work[6:10], work[10:14], work[14:16], work[16:19]
    alpha_lo, alpha_hi = fast_params[4][0], fast_params[4][fast_params[4].shape[0] - 1]
    margin, m_f, m_s, flare_binds = _decomposition_margins(state, fast_vf, slow_vf, pm, maps, signs, slow_read,
                                                           alpha_hi, work)
    if flare_binds:  # the hardest wings-level pull-up
        return alpha_hi, 0.0, margin, m_f, m_s
    _fast_optimal_control(xf, gf, fast_params, uf)
    alpha, mu_max = uf[0], fast_params[0][8]
    if m_f <= m_s:  # the fast margin binds: its exact optimum, on the slow value's turn side
        if uf[1] == 0.0:
            return alpha, 0.0, margin, m_f, m_s
        side = signs[1] * math.copysign(1.0, gs[3]) if gs[3] != 0.0 else _toward_runway_heading(state[5])
        return alpha, side * mu_max, margin, m_f, m_s
    if slow_read[0]:  # the plan the height march makes, read at the state (testbed.queries)
        us[1], us[2], _best = slow_plan(state, slow_vf, slow_read[1], maps[:3], slow_read[2], slow_read[3],
                                        slow_params[1], slow_params[2], slow_params[3], slow_params[4])
        turn_known = us[2] != 0.0
    else:
        _slow_optimal_control(xs, gs, slow_params, us)
        turn_known = gs[3] != 0.0
    side = math.copysign(1.0, us[2]) if turn_known else _toward_runway_heading(state[5])
    # the slow margin binds: fly its optimal pseudo-control, the flight path gamma* and
    # the turn psi_dot*, with the lift that brings gamma to gamma* at GAMMA_GAIN_PER_S
    h, v, gamma = max(state[0], 0.0), state[3], state[4]
    g = lift_drag_gravity(pm, h, v, alpha)[2]
    mu = min(math.atan(abs(us[2]) * v / g), mu_max) if turn_known else 0.0
    lift = (v * GAMMA_GAIN_PER_S * (us[1] - gamma) + g * math.cos(gamma)) / math.cos(mu)
    return alpha_for_lift(pm, h, v, lift, alpha_lo, alpha_hi), side * mu, margin, m_f, m_s


@nb.njit(cache=True)
def _decomposition_speed(state, fast_vf, fast_params, pm, maps, energy, work, plan, bank_now, above):
    """(alpha rad, bank rad, margin, fast margin, slow margin) of the combination rule for
    an energy-aware slow value (testbed.energy_slow): as _decomposition for the flare and
    fast parts; where the slow margin binds, its plan (gamma*, signed bank mu*) is flown
    with mu* and the lift that brings gamma to gamma* at GAMMA_GAIN_PER_S, its vertical
    part at the vehicle's actual bank bank_now (rad; NaN: unknown, mu*'s): the inner loop
    takes a second or more to roll to mu*, and a lift sized for mu* while still banked
    steeper sinks (JSBSim traces: 40 deg of bank left at 25 ft, the touchdown sink 28
    ft/s). plan (4) receives the slow reading's plan and worst wind corner. energy: the
    arguments of energy_slow.read after state, up to out. above: -inf for the whole
    evaluation; else, where the fast and flare margins are above it, the slow reading may
    stop once it proves the margin above it too (energy_read.read's stop_below): then
    plan is all NaN and the result (NaN, NaN, a lower bound of the margin above `above`,
    m_f, a lower bound of m_s)."""
    xf, gf, uf = work[0:3], work[3:6], work[14:16]
    xf[0], xf[1], xf[2] = stretch(state[0], maps[5], 0.0), state[3], stretch(state[4], maps[3], maps[4])
    vf, on_fast = lookup(fast_vf, xf, gf)
    alpha_lo, alpha_hi = fast_params[4][0], fast_params[4][fast_params[4].shape[0] - 1]
    m_flare = flare_margin(state, energy[3], energy[8][1], energy[8][4])  # Envelope.margin's flare limit
    stop = -above if above > -math.inf and on_fast and min(-vf, m_flare) > above else -math.inf
    vs, on_slow = energy_read(state, energy[0], energy[1], energy[2], energy[3], energy[4], energy[5], energy[6],
                              energy[7], energy[8], energy[9], energy[10], energy[11], energy[12], energy[13],
                              energy[14], energy[15], energy[16], energy[17], plan, bank_now, stop)
    m_f, m_s = -vf, -vs
    if stop > -math.inf and plan[0] != plan[0]:  # the reading stopped: the margin is proven above `above`
        return math.nan, math.nan, (min(m_f, m_flare, m_s) if on_fast and on_slow else np.nan), m_f, m_s
    if m_flare < m_f:
        m_f = m_flare
        if m_flare <= m_s:
            return alpha_hi, 0.0, (min(m_f, m_s) if on_fast and on_slow else np.nan), m_f, m_s
    margin = min(m_f, m_s) if on_fast and on_slow else np.nan
    _fast_optimal_control(xf, gf, fast_params, uf)
    alpha, mu_max = uf[0], fast_params[0][8]
    if m_f <= min(m_s, FAST_PRIORITY_MARGIN):
        if uf[1] == 0.0:
            return alpha, 0.0, margin, m_f, m_s
        side = math.copysign(1.0, plan[1]) if plan[1] != 0.0 else _toward_runway_heading(state[5])
        return alpha, side * mu_max, margin, m_f, m_s
    h, v, gamma = max(state[0], 0.0), state[3], state[4]
    g = lift_drag_gravity(pm, h, v, alpha)[2]
    mu = plan[1]
    tilt = min(abs(bank_now), mu_max) if bank_now == bank_now else mu
    lift = (v * GAMMA_GAIN_PER_S * (plan[0] - gamma) + g * math.cos(gamma)) / math.cos(tilt)
    return alpha_for_lift(pm, h, v, lift, alpha_lo, alpha_hi), mu, margin, m_f, m_s


@nb.njit(cache=True)
def _sixd(state, vf, pm, alphas, maps, consts, work):
    """(alpha rad, bank rad, margin) maximising d(margin)/dt of the 6D value at the state.
    consts = [sign (+1 where the set is V >= 0), mu_max, cos, sin, tan of mu_max]."""
    x, p = work[0:6], work[6:12]
    x[0], x[1], x[2] = stretch(state[0], maps[0], 0.0), stretch(state[1], maps[1], 0.0), stretch(state[2], maps[2], 0.0)
    x[3], x[4], x[5] = state[3], state[4], state[5]
    value, on_grid = lookup(vf, x, p)
    sign = consts[0]
    v, cg = x[3], math.cos(x[4])
    a, b = sign * p[4] / v, sign * p[5] / (v * cg)
    up, mu_up = _bank_best(a, b, consts[2], consts[3], consts[4])         # lift >= 0
    down, mu_down = _bank_best(-a, -b, consts[2], consts[3], consts[4])   # lift < 0
    best, alpha, bank = -1e300, alphas[0], 0.0
    for k in range(alphas.shape[0]):
        lift, drag, _g = lift_drag_gravity(pm, max(state[0], 0.0), v, alphas[k])
        score = -sign * p[3] * drag + (lift * up if lift >= 0.0 else -lift * down)
        if score > best:
            best, alpha, bank = score, alphas[k], (mu_up if lift >= 0.0 else mu_down)
    return alpha, bank, (sign * value if on_grid else np.nan)


@nb.njit(cache=True)
def _worst_wind(h, px, py, sign, altitude_ft, bounds):
    """The corner of the wind box at height h (ft) that most reduces sign * V, for the x
    and y costates px, py (any positive scaling)."""
    wx_lo, wx_hi, wy_lo, wy_hi = wind_bound(altitude_ft, bounds, max(h, 0.0))
    return (wx_lo if sign * px > 0.0 else wx_hi), (wy_lo if sign * py > 0.0 else wy_hi)


class Policy:
    """The envelope's optimal command and worst wind at any state, with everything built
    once: the fast and slow systems (from `problem` and the envelope's grids and stretch
    maps) or the 6D model, and the value functions as compiled-lookup arrays."""

    def __init__(self, envelope, problem, source="decomposition"):
        if source not in SOURCES:
            raise ValueError(f"source is {source!r}, expected one of {SOURCES}")
        if source == "6d" and envelope.sixd is None:
            raise ValueError("source '6d' needs an envelope with a 6D value function (envelope spec sixd_grid)")
        self.source = source
        self._last_key, self._last = None, None
        self._speed_axis = False
        d = problem.domain
        pm = problem.point_mass()
        stretch = envelope.meta.get("stretch", {})
        (s_h, _), (s_x, _), (s_y, _) = (tuple(stretch.get(k, (0.0, 0.0))) for k in ("h", "x", "y"))
        s_g, c_g = tuple(stretch.get("gamma", (0.0, 0.0)))
        s_fh = tuple(stretch.get("fast_h", (s_h, 0.0)))[0]
        self._pm = pm
        self._maps = np.array([s_h, s_x, s_y, s_g, c_g, s_fh])
        self._wind = problem.wind.bound_table(problem.wind_bound_sigmas)
        self._work = np.zeros(48)
        # the state every kernel reads (its argument types then never change: _compiled)
        # and the kernels' compiled functions, each bound at its first call (_direct)
        self._s, self._entries = np.empty(6), {}
        if source == "6d":
            self._vf = lookup_args(envelope.sixd)
            sign = 1.0 if _mode(envelope.sixd) == "max" else -1.0
            mu = d.max_bank_rad
            self._consts = np.array([sign, mu, math.cos(mu), math.sin(mu), math.tan(mu)])
            self._alphas = candidate_alphas(pm.alpha_bp_deg, d.min_alpha_rad, d.max_alpha_rad)
            return
        fast, slow = envelope.fast, envelope.slow
        self._speed_axis = bool(slow.metadata.get("speed_axis", False))
        if self._speed_axis:  # the energy-aware slow value (testbed.energy_slow)
            from testbed.envelope import energy_read_args
            self._fast = FastRLV(pm, fast.grid, (d.min_alpha_rad, d.max_alpha_rad), d.max_bank_rad,
                                 control_mode=_mode(fast), stretch_h_ft=s_fh, stretch_gamma_rad=(s_g, c_g))
            self._fast_vf = lookup_args(fast)
            self._energy = energy_read_args(envelope)
            self._plan = np.zeros(5)  # the reading's plan, and its warm start (energy_read.read)
            return
        self._signs = np.array([1.0 if _mode(vf) == "max" else -1.0 for vf in (fast, slow)])
        # paper_grid=0: the controller optimises over the exact breakpoint alphas whatever
        # control grid the envelope was solved with.
        self._fast = FastRLV(pm, fast.grid, (d.min_alpha_rad, d.max_alpha_rad), d.max_bank_rad,
                             control_mode=_mode(fast), stretch_h_ft=s_fh, stretch_gamma_rad=(s_g, c_g))
        h_nodes = slow.grid.coordinate_vectors[0]
        combos = pseudo_controls(problem, fast, h_nodes, envelope.formulation == "reach-avoid")
        self._slow = SlowRLV(slow.grid, combos, problem.wind_box(to_physical(h_nodes, s_h)),
                             control_mode=_mode(slow), stretch_ft=(s_h, s_x, s_y))
        self._fast_vf, self._slow_vf = lookup_args(fast), lookup_args(slow)
        if "marched_in" in slow.metadata:  # reach-avoid: read along the flight path (testbed.queries)
            table = envelope.meta["wind_bound_table"]
            self._slow_read = (True, to_physical(h_nodes, s_h), np.array(table["altitude_ft"], float),
                               np.array(table["bounds"], float), problem.touchdown.max_sink_fps)
        else:
            self._slow_read = (False, np.zeros(1), np.zeros(1), np.zeros((4, 1)), 0.0)

    @staticmethod
    def _key(state6, bank_now):
        return (float(state6[0]), float(state6[1]), float(state6[2]), float(state6[3]), float(state6[4]),
                float(state6[5]), float(bank_now) if bank_now == bank_now else None)  # NaN != NaN

    def _run(self, state6, bank_now=math.nan):
        """Evaluate at state6 unless it is the state evaluated last (the work buffer then
        still holds its grid point and gradient): the flight loop asks for the worst wind
        and the command at the same state, and a decision is the costly part. bank_now: the
        vehicle's actual bank (rad), for the energy-aware plan's lift (NaN: unknown)."""
        key = self._key(state6, bank_now)
        if key != self._last_key:
            s = self._state(state6)
            if self.source != "6d" and self._speed_axis:
                self._last = self._compiled(_decomposition_speed, (s, self._fast_vf, self._fast.params, self._pm,
                                                                   self._maps, self._energy, self._work, self._plan,
                                                                   float(bank_now), -math.inf))
            elif self.source == "6d":
                self._last = self._compiled(_sixd, (s, self._vf, self._pm, self._alphas, self._maps, self._consts,
                                                    self._work))
            else:
                self._last = self._compiled(_decomposition, (s, self._fast_vf, self._slow_vf, self._fast.params,
                                                             self._slow.params, self._pm, self._maps, self._signs,
                                                             self._slow_read, self._work))
            self._last_key = key
        return self._last

    def _state(self, state6):
        """state6 (h, x, y, V, gamma, psi) copied into the Policy's own float64 buffer."""
        self._s[:] = state6
        return self._s

    def _compiled(self, kernel, args):
        """kernel(*args), straight to its compiled function after the first call (_direct):
        every call passes the same argument types (the state is the Policy's buffer, the
        others its arrays and floats)."""
        entry = self._entries.get(kernel)
        if entry is not None:
            return entry(*args)
        result = kernel(*args)
        self._entries[kernel] = _direct(kernel, args) if DIRECT_CALLS else kernel
        return result

    def forget(self):
        """Drop the last evaluation: a compiled caller (_decide_energy) has used the buffers."""
        self._last_key, self._last = None, None

    def evaluate(self, state6, bank_now=math.nan):
        """(alpha rad, bank rad, margin) at one state (h, x, y, V, gamma, psi); margin NaN
        off the grids. bank_now: the vehicle's actual bank (rad), if known (_decomposition_speed)."""
        return self._run(state6, bank_now)[:3]

    def evaluated_margin(self, state6):
        """Envelope.margin(state6) for an energy-aware envelope (the same value: min of the
        fast, flare and slow margins) if the last evaluation was worst_wind's at state6 (the
        worst-case wind mode asks for both at every guidance step: one reading instead of
        two), else None (Envelope.margin is then the cheaper query)."""
        if self.source == "6d" or not self._speed_axis or self._key(state6, math.nan) != self._last_key:
            return None
        return self._last[2]

    def margin_exceeds(self, state6, threshold, bank_now=math.nan):
        """Whether evaluate(state6, bank_now)'s margin is above `threshold` (False off the
        grids), with less work on an energy-aware envelope: its slow reading stops at the
        first pseudo-control that proves it (the test _decide_energy makes of the predicted
        state, which needs no command while the nominal one flies). A reading that did not
        stop is the whole evaluation, kept for an evaluate() at the same state."""
        if self.source == "6d" or not self._speed_axis:
            return self.evaluate(state6, bank_now)[2] > threshold
        key = self._key(state6, bank_now)
        if key == self._last_key:
            return self._last[2] > threshold
        result = self._compiled(_decomposition_speed, (self._state(state6), self._fast_vf, self._fast.params,
                                                       self._pm, self._maps, self._energy, self._work, self._plan,
                                                       float(bank_now), float(threshold)))
        # a stopped reading leaves no plan in the buffers worst_wind reads: nothing cached
        self._last, self._last_key = (result, key) if self._plan[0] == self._plan[0] else (None, None)
        return result[2] > threshold

    def parts(self, state6):
        """Decomposition only: (alpha, bank, margin, fast margin, slow margin)."""
        return self._run(state6)

    def worst_wind(self, state6):
        """(W_x, W_y) ft/s: the wind of the bound at the state's h that most reduces the
        margin, from the slow (decomposition) or 6D value's gradient."""
        if self.source != "6d" and not self._speed_axis:
            if self._last_key is not None and self._last_key[:6] == self._key(state6, math.nan)[:6]:
                # evaluated at this state (any bank): its slow gradient is in the work buffer
                return _worst_wind(float(state6[0]), self._work[11], self._work[12], self._signs[1], *self._wind)
            self.forget()  # the margins' gradient alone, no command: the work buffer is overwritten
            alpha_hi = self._fast.params[4][-1]
            wx, wy = self._compiled(_decomposition_worst_wind, (self._state(state6), self._fast_vf, self._slow_vf,
                                                                self._pm, self._maps, self._signs, self._slow_read,
                                                                float(alpha_hi), self._work, *self._wind))
            return float(wx), float(wy)
        self._run(state6)  # leaves the clamped grid state and its gradient in the work buffer
        if self.source != "6d":  # the energy-aware slow reading's worst corner
            return float(self._plan[2]), float(self._plan[3])
        return _worst_wind(float(state6[0]), self._work[7], self._work[8], self._consts[0], *self._wind)


def optimal_command(envelope, problem, state6, source="decomposition"):
    """(alpha rad, bank rad): the envelope's optimal command at state6 (module docstring).
    Builds the systems on every call; a SafetyController (or a Policy) builds them once."""
    alpha, bank, _margin = Policy(envelope, problem, source).evaluate(np.asarray(state6, dtype=np.float64))
    return alpha, bank


# False: the kernels a Policy binds from then on (at their first call, Policy._compiled;
# its SafetyController's decision among them) stay behind numba's dispatcher: _direct's
# baseline in benchmarks/bench_sim.py
DIRECT_CALLS = True


def _direct(kernel, args):
    """The compiled function that numba's dispatcher `kernel` has just run on args, to be
    called on arguments of exactly the same types without the dispatcher: at every call it
    resolves each argument's type, and for a decision's arguments (the envelope's tuples of
    some 60 arrays, and named tuples, which take Python's slow path) that costs about
    5.5 us (a compiled function of the same arguments doing nothing: 9.1 us through the
    dispatcher, 3.4 us straight). A caller whose argument types can change must not use it:
    the compiled function trusts its signature. Where the dispatcher ran no overload of
    exactly these types (it converted one), the dispatcher itself."""
    try:
        return kernel.get_overload(tuple(nb.typeof(a) for a in args))
    except KeyError:
        return kernel


LOOK_AHEAD_STEP_S = 0.5  # RK4 step of the nominal look-ahead (s)
PREDICTION_STEP_S = 0.05  # midpoint step of the lead's prediction (s): the loop's 3 rad/s poles well resolved


@nb.njit(cache=True)
def predict(pm, state, alpha, alpha_rate, bank, bank_rate, alpha_cmd, bank_cmd, wx, wy, lead_s, loop):
    """The point mass lead_s (s) on from state while the attitude loop carries alpha and
    bank (rad, rates rad/s) toward the commands held (rad), in the wind (wx, wy) ft/s.
    SafetyController passes the present attitude as the commands: the prediction then
    carries the attitude's present motion on through the loop's dynamics (its momentum,
    damped), without the command about to be decided.

    loop: the Vehicle's attitude_loop (rlv.xml's inner loop: each angle accelerates at
    k (command - angle) - c rate, clipped to +-limit rad/s^2). Midpoint steps of the point
    mass (pointmass.midpoint_scalars) of at most PREDICTION_STEP_S, each flown at the
    attitude of its middle; the loop is integrated in two half steps (semi-implicit Euler)
    per step. That attitude is the error's source: RK4 steps (until stop 34) gave the
    same 0.6 s prediction within 0.08 deg of gamma of a fine reference, as these do, in
    twice the derivatives (benchmarks/prediction_accuracy.py)."""
    n = max(1, int(math.ceil(lead_s / PREDICTION_STEP_S - 1e-9)))
    dt = lead_s / n
    h, x, y, V, gamma, psi = state[0], state[1], state[2], state[3], state[4], state[5]
    for _ in range(n):
        alpha, alpha_rate, bank, bank_rate, alpha_mid, bank_mid = attitude_step(
            alpha, alpha_rate, bank, bank_rate, alpha_cmd, bank_cmd, loop, dt)
        h, x, y, V, gamma, psi = midpoint_scalars(pm, held_controls(pm, alpha_mid, bank_mid), h, x, y, V, gamma, psi,
                                                  wx, wy, dt)
    out = np.empty(6)
    out[0], out[1], out[2], out[3], out[4], out[5] = h, x, y, V, gamma, psi
    return out


@nb.njit(cache=True)
def attitude_step(alpha, alpha_rate, bank, bank_rate, alpha_cmd, bank_cmd, loop, dt):
    """One step of dt (s) of the attitude loop (predict's `loop`) toward the commands, in
    two semi-implicit Euler half steps: (alpha, alpha rate, bank, bank rate) at its end
    and (alpha, bank) at its middle, the attitude a prediction step flies (rad, rad/s)."""
    alpha_mid, bank_mid = alpha, bank
    for half in range(2):
        accel = min(max(loop[0] * (alpha_cmd - alpha) - loop[1] * alpha_rate, -loop[2]), loop[2])
        alpha_rate += accel * 0.5 * dt
        alpha += alpha_rate * 0.5 * dt
        accel = min(max(loop[3] * (bank_cmd - bank) - loop[4] * bank_rate, -loop[5]), loop[5])
        bank_rate += accel * 0.5 * dt
        bank += bank_rate * 0.5 * dt
        if half == 0:
            alpha_mid, bank_mid = alpha, bank
    return alpha, alpha_rate, bank, bank_rate, alpha_mid, bank_mid


class SafetyController:
    """Least-restrictive safety filter over an Envelope: passes the nominal (alpha, bank)
    while the margin is above `margin`, commands the envelope's optimal ones from when it
    is not until it exceeds `margin + hysteresis` (dimensionless margins).

    lead_s (s): the attitude loop's latency, compensated. A command acts only once the
    inner loop has moved alpha and bank to it (JSBSim's RLV: about 1.2 s to swing alpha
    across its box at its 1 rad/s^2 limit), while the point mass the envelope was computed
    for turns at once. Given the vehicle's actual alpha, bank, their rates and the wind,
    the controller predicts the state lead_s ahead on the point mass with the attitude's
    present motion carried on by the vehicle's inner loop (predict, commanded to the
    present attitude; the loop's gains from the aircraft file) and commands the envelope's
    optimal control *there*; it takes over when the margin there or now is at or below the
    threshold. The prediction does not use the commands sent before: fed back, the last
    command made the commands chatter (alpha reversing by more than 5 deg 13 times as
    often, docs/envelope.md). Where the prediction is below the runway (the last lead_s
    before touchdown) there is no plan there, and the command is the present state's
    optimum. lead_s = 0, or no actual attitude given, is the plain filter at the present
    state.

    look_ahead_s (s, with the lead): also take over when the margin is at or below the
    threshold where the *nominal* command, held from the predicted state for look_ahead_s
    (RK4 steps of at most LOOK_AHEAD_STEP_S), would take the vehicle: a pilot steering
    towards the boundary is stopped while there is still room, instead of at the
    threshold, where the margin falls faster than the attitude loop can answer. 0: off."""

    def __init__(self, envelope, problem, margin, hysteresis, source="decomposition", lead_s=0.0, look_ahead_s=0.0):
        if not (math.isfinite(margin) and hysteresis >= 0.0 and math.isfinite(hysteresis)):
            raise ValueError(f"margin ({margin}) must be finite and hysteresis ({hysteresis}) finite and >= 0")
        for name, value in (("lead_s", lead_s), ("look_ahead_s", look_ahead_s)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} ({value}) must be finite and >= 0")
        self.margin, self.hysteresis, self.lead_s = float(margin), float(hysteresis), float(lead_s)
        self.look_ahead_s = float(look_ahead_s)
        # the look-ahead's RK4 steps (0: off) and their length (s), fixed with look_ahead_s
        self._look_steps = (max(1, math.ceil(self.look_ahead_s / LOOK_AHEAD_STEP_S - 1e-9))
                            if self.look_ahead_s > 0.0 else 0)
        self._look_dt_s = self.look_ahead_s / max(self._look_steps, 1)
        self.policy = Policy(envelope, problem, source)
        self._envelope, self._source = envelope, source
        # an energy-aware envelope's decisions with the lead are one compiled call
        # (_decide_energy); its look-ahead and present readings have (work, plan) buffers
        # of their own, each plan buffer the warm start of its own kind of state
        # (energy_read.read), as the Policy's is of the predicted states
        self._held = self._present = None
        if source != "6d" and self.policy._speed_axis:
            self._held, self._present = (np.empty(6), np.zeros(5)), (np.empty(6), np.zeros(5))
        # a V-free decomposition's decisions with the lead are one compiled call too
        # (_decide_decomposition); the 6D envelope's go call by call
        self._fused = source != "6d" and not self.policy._speed_axis
        # the compiled decision (kernel, its fixed trailing arguments), taken at the first
        # decision with the lead (_compiled_decision)
        self._decision = self._tail = None
        self.interventions = []
        self.intervening = False
        self._state, self._attitude = np.empty(6), np.empty(4)
        self._loop = np.array(problem.vehicle.attitude_loop, dtype=np.float64)

    def decide(self, t_s, state6, nominal_alpha_rad, nominal_bank_rad, attitude=None, wind_fps=(0.0, 0.0)):
        """-> (alpha_cmd_rad, bank_cmd_rad, intervening, margin) at time t_s for the state
        (h, x, y, V, gamma, psi) in ft, ft/s, rad; margin (the present state's) NaN off the
        grids. attitude: the vehicle's actual (alpha, bank) in rad, or (alpha, bank,
        alpha_rate, bank_rate) with the inner loop's rates in rad/s (0 when left out), and
        wind_fps its wind (W_x, W_y), for the lead (class docstring)."""
        s = self._state
        _six(state6)
        s[:] = state6  # one copy: unpacking the array costs 0.8 us more
        # the threshold that applies now: taking over below margin, handing back above
        # margin + hysteresis; the controller flies (or goes on flying) unless the margin
        # is above it (NaN, an unknown value, is not trusted)
        threshold = self.margin + (self.hysteresis if self.intervening else 0.0)
        lead, a = self.lead_s > 0.0 and attitude is not None, self._attitude
        if lead:  # (alpha, bank, alpha rate, bank rate), the rates 0 where left out
            a[0], a[1] = attitude[0], attitude[1]
            a[2], a[3] = (attitude[2], attitude[3]) if len(attitude) > 2 else (0.0, 0.0)
        if lead and self._present is not None:
            margin = self.policy.evaluated_margin(s)  # the present margin, if worst_wind has just read it
            self.policy.forget()  # the kernel uses its buffers: no evaluation of them is kept, even if it raises
            alpha, bank, clear, margin = self._compiled_decision(
                (s, float(nominal_alpha_rad), float(nominal_bank_rad), a, float(wind_fps[0]), float(wind_fps[1]),
                 threshold, self.intervening, margin is not None, 0.0 if margin is None else float(margin)))
        elif lead and self._fused:  # a V-free decomposition: the same rule in one compiled call
            self.policy.forget()  # the kernel uses the Policy's work buffer
            alpha, bank, clear, margin = self._compiled_decision(
                (s, float(nominal_alpha_rad), float(nominal_bank_rad), a, float(wind_fps[0]), float(wind_fps[1]),
                 threshold))
        elif lead:  # the 6D envelope: the same rule, call by call
            margin = self._envelope.margin(s, self._source)  # the present margin, logged
            ahead = predict(self.policy._pm, s, a[0], a[2], a[1], a[3], a[0], a[1], wind_fps[0], wind_fps[1],
                            self.lead_s, self._loop)
            # every test below only asks "above the threshold?", and runs only where the
            # ones before it passed: the margin at the predicted state, then the look-ahead
            # (it can only lower the margin); the command is evaluated only if it flies
            clear = (margin > threshold and self.policy.margin_exceeds(ahead, threshold, a[1])
                     and (self.look_ahead_s <= 0.0
                          or self._nominal_clear(ahead, nominal_alpha_rad, nominal_bank_rad, wind_fps, threshold)))
            if not clear:
                # predicted below the runway: no plan there, fly the present's
                alpha, bank, _m = self.policy.evaluate(ahead if ahead[0] > 0.0 else s, a[1])
        else:
            alpha, bank, margin = self.policy.evaluate(s)
            clear = margin > threshold
        if self.intervening and clear:
            self.intervening = False
            self.interventions[-1] = (self.interventions[-1][0], t_s)
        elif not self.intervening and not clear:
            self.intervening = True
            self.interventions.append((t_s, None))
        if self.intervening:
            return alpha, bank, True, margin
        return nominal_alpha_rad, nominal_bank_rad, False, margin

    def _compiled_decision(self, head):
        """The compiled decision (_decide_energy or _decide_decomposition) on head, the
        arguments that change from one decision to the next, followed by the fixed ones,
        through the Policy's Policy._compiled (straight to the compiled function after the
        first call). The kernel and its fixed arguments (the Policy's arrays, final by then)
        are taken at the first decision; head's are the controller's own buffers, floats
        and bools, of the same types at every decision."""
        if self._tail is None:
            p = self.policy
            if self._present is not None:
                self._decision, self._tail = _decide_energy, (
                    self.lead_s, self._loop, self._look_steps, self._look_dt_s, p._fast_vf, p._fast.params, p._pm,
                    p._maps, p._energy, p._work, p._plan, self._envelope._fast_sign, self._present, self._held)
            else:
                self._decision, self._tail = _decide_decomposition, (
                    self.lead_s, self._loop, self._look_steps, self._look_dt_s, p._fast_vf, p._slow_vf,
                    p._fast.params, p._slow.params, p._pm, p._maps, p._signs, p._slow_read, p._work)
        return self.policy._compiled(self._decision, head + self._tail)

    def _nominal_clear(self, state, alpha_rad, bank_rad, wind_fps, threshold):
        """Whether the margin is above threshold where the nominal command held for
        look_ahead_s from state takes the point mass (False off the grids, below the runway
        among them)."""
        if self._look_steps > 0:
            state = rk4_held(self.policy._pm, state, alpha_rad, bank_rad, wind_fps[0], wind_fps[1], self._look_dt_s,
                             self._look_steps)
        return self._envelope.margin_exceeds(state, threshold, self._source)

    def worst_wind(self, state6):
        """(W_x, W_y) ft/s inside the envelope's wind bound at h, minimising the margin."""
        _six(state6)
        return self.policy.worst_wind(state6)  # it copies the state into its own buffer


def _six(state6):
    """Raise unless state6 holds six values (a slice assignment would spread fewer)."""
    if len(state6) != 6:
        raise ValueError(f"state must be (h, x, y, V, gamma, psi): six values, got {len(state6)}")


@nb.njit(cache=True)
def _decide_decomposition(state, nominal_alpha, nominal_bank, attitude, wx, wy, threshold, lead_s, loop, steps, dt_s,
                          fast_vf, slow_vf, fast_params, slow_params, pm, maps, signs, slow_read, work):
    """SafetyController.decide with the lead on a V-free decomposition envelope (the paper's
    or the reach-avoid one), in one compiled call instead of four to six from Python
    (numba's dispatch over the systems' parameter tuples: 10 to 20 us a decision): the
    rule of decide's Python path, each "above the threshold?" asked of the margin alone
    (_decomposition_margins, Envelope.margin's value) and the command evaluated only where
    the controller flies. attitude: (alpha, bank, alpha rate, bank rate) rad, rad/s; the
    arguments after dt_s are the Policy's. Returns (alpha, bank, clear, present margin);
    alpha and bank NaN where clear (the nominal command flies)."""
    alpha_hi = fast_params[4][fast_params[4].shape[0] - 1]
    margin = _decomposition_margins(state, fast_vf, slow_vf, pm, maps, signs, slow_read, alpha_hi, work)[0]
    ahead = predict(pm, state, attitude[0], attitude[2], attitude[1], attitude[3], attitude[0], attitude[1], wx, wy,
                    lead_s, loop)
    clear = margin > threshold and _decomposition_margins(ahead, fast_vf, slow_vf, pm, maps, signs, slow_read,
                                                          alpha_hi, work)[0] > threshold
    if clear and steps > 0:  # the nominal command held from the predicted state
        look = rk4_held(pm, ahead, nominal_alpha, nominal_bank, wx, wy, dt_s, steps)
        clear = _decomposition_margins(look, fast_vf, slow_vf, pm, maps, signs, slow_read, alpha_hi,
                                       work)[0] > threshold
    if clear:
        return math.nan, math.nan, True, margin
    # predicted below the runway: no plan there, fly the present's
    alpha, bank, _m, _f, _s = _decomposition(ahead if ahead[0] > 0.0 else state, fast_vf, slow_vf, fast_params,
                                             slow_params, pm, maps, signs, slow_read, work)
    return alpha, bank, False, margin


@nb.njit(cache=True)
def _held_margin_exceeds(pm, state, alpha, bank, wx, wy, steps, dt_s, fast_sign, energy, work, plan, threshold):
    """Envelope.margin_exceeds(state', threshold) of an energy-aware envelope, where state'
    is the point mass `steps` RK4 steps of dt_s (s) on from state holding alpha and bank
    (rad) in the wind (wx, wy) ft/s: the nominal look-ahead (SafetyController) in one
    compiled call instead of steps + 1 from Python (the same steps and the same reading)."""
    state = rk4_held(pm, state, alpha, bank, wx, wy, dt_s, steps)
    return margin_one(state, fast_sign, energy, work, plan, threshold) > threshold


@nb.njit(cache=True)
def _decide_energy(state, nominal_alpha, nominal_bank, attitude, wx, wy, threshold, intervening, margin_known,
                   known_margin, lead_s, loop, steps, dt_s, fast_vf, fast_params, pm, maps, energy, work, plan,
                   fast_sign, present, held):
    """SafetyController.decide with the lead on an energy-aware envelope, in one compiled
    call instead of five to seven (each costing about 5 us of numba's dispatch over the
    envelope's arrays): the rule of decide's Python path (the 6D envelope's), with the
    energy-aware readings' economies: the "above the threshold?" readings stop once they
    prove it, and the predicted state is read in full first while the controller flies
    (it most often flies on; the test there then reads no more). attitude:
    (alpha, bank, alpha rate, bank rate) rad, rad/s; present and held: (work, plan) buffers of
    the present and look-ahead readings; work and plan the Policy's (the predicted
    state's). known_margin: the present margin when margin_known (worst_wind's evaluation
    at the same state). Returns (alpha, bank, clear, present margin); alpha and bank NaN
    where clear (the nominal command flies)."""
    margin = known_margin if margin_known else margin_one(state, fast_sign, energy, present[0], present[1], -math.inf)
    ahead = predict(pm, state, attitude[0], attitude[2], attitude[1], attitude[3], attitude[0], attitude[1], wx, wy,
                    lead_s, loop)
    bank_now = attitude[1]
    alpha, bank, evaluated = math.nan, math.nan, False
    if intervening and ahead[0] > 0.0:  # flying, it most often flies on: the command there read in full at once
        alpha, bank, m_ahead, _f, _s = _decomposition_speed(ahead, fast_vf, fast_params, pm, maps, energy, work, plan,
                                                            bank_now, -math.inf)
        evaluated = True
    clear = margin > threshold
    if clear:
        if evaluated:
            clear = m_ahead > threshold
        else:
            a, b, m_ahead, _f, _s = _decomposition_speed(ahead, fast_vf, fast_params, pm, maps, energy, work, plan,
                                                         bank_now, threshold)
            clear = m_ahead > threshold
            if plan[0] == plan[0]:  # a reading that did not stop is the whole evaluation
                alpha, bank, evaluated = a, b, True
    if clear and steps > 0:
        clear = _held_margin_exceeds(pm, ahead, nominal_alpha, nominal_bank, wx, wy, steps, dt_s, fast_sign, energy,
                                     held[0], held[1], threshold)
    if clear:
        return math.nan, math.nan, True, margin
    if not ahead[0] > 0.0:  # predicted below the runway: no plan there, fly the present's
        alpha, bank, _m, _f, _s = _decomposition_speed(state, fast_vf, fast_params, pm, maps, energy, work, plan,
                                                       bank_now, -math.inf)
    elif not evaluated:
        alpha, bank, _m, _f, _s = _decomposition_speed(ahead, fast_vf, fast_params, pm, maps, energy, work, plan,
                                                       bank_now, -math.inf)
    return alpha, bank, False, margin


def fly_point_mass(policy, problem, state, worst_wind=True, dt_s=0.05, t_max_s=400.0):
    """The point-mass model (the envelope's own model) flown with the policy's command from
    `state` until h < 0, against the policy's worst-case wind (or in calm air), as a flight
    in JSBSim ends: at touchdown, on leaving the flight domain (problem.domain: stall,
    ceiling, x, y, speed and gamma limits, checked every step) or at the time limit. The
    envelope's consistency check: from inside, this should land within every limit.
    Returns (touchdown state interpolated to h = 0, or None; smallest margin on the way;
    "" at touchdown, else why the flight ended)."""
    pm, domain = problem.point_mass(), problem.domain
    s, worst, t = np.array(state, dtype=np.float64), math.inf, 0.0
    while s[0] > 0.0 and t < t_max_s:
        reason = domain.why_outside(s) if np.isfinite(s).all() else "non-finite state"
        if reason:
            return None, worst, reason
        alpha, bank, margin = policy.evaluate(s)
        worst = min(worst, margin)
        wx, wy = policy.worst_wind(s) if worst_wind else (0.0, 0.0)
        new = rk4_step(pm, s, alpha, bank, wx, wy, dt_s)
        if new[0] <= 0.0:
            return s + (new - s) * (s[0] / (s[0] - new[0])), worst, ""
        s, t = new, t + dt_s
    if not np.isfinite(s).all():
        return None, worst, "non-finite state"
    return None, worst, f"time limit: {t_max_s:g} s" if s[0] > 0.0 else "started on or below the runway"
