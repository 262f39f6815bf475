"""The RLV's reachability problems as `reach` systems: fast (h, V, gamma), slow
(h, x, y, psi) and the full 6D model, all from the point-mass equations of ERRATA.md.

Structure exploited (ARCHITECTURE.md, "Known hard parts"):
- Bank enters through cos(mu) and sin(mu) of one angle: its optimum is closed-form. In
  the fast problem only cos(mu) appears (the best cos(mu) is 1 or cos(mu_max), by the
  sign of p_gamma L); in 6D the bank terms are (L/mV) R cos(mu - mu*), maximised over
  |mu| <= mu_max in closed form.
- For a fixed Mach number the aero tables are linear in alpha between breakpoints, so
  p.f is piecewise linear in alpha and its optimum over [alpha_min, alpha_max] lies at a
  breakpoint or an end: searching those few alphas is exact for the tabulated model.
- Lift and drag per unit mass depend on (h, V) only: they are tabulated once per grid
  node and per candidate alpha, so the Hamiltonians do no atmosphere or table work.
- The wind is a box disturbance in x and y only: its worst case is closed-form.
Below the runway (h < 0) and outside the flight domain (on the reach-avoid grids, which
extend past both) the flight has ended, by touchdown or by failure: the Hamiltonians
and dissipation bounds are 0 there, so those values stay terminal and the projection
max(min(V, l), g) alone sets them.
Grid coordinates may be stretched (testbed.stretch) along h (all systems) and x, y
(slow, 6D): the systems then work in grid coordinates, dividing each stretched costate
component by dq/dxi at its node, and their dynamics return d(xi)/dt.
The Hamiltonians are evaluated at grid nodes (as the solver does); they find their node
by rounding, so they must be called with the grid they were built for. Optimal controls
are computed from the exact aero model at any state (for the safety controller).
"""

import math

import numba as nb
import numpy as np

from reach.dynamics import System
from testbed.aero import coefficients
from testbed.atmosphere import density_speed_of_sound, exponential_density_speed_of_sound, gravity_fps2
from testbed.pointmass import lift_drag_gravity
from testbed.stretch import jacobian, to_physical

_JIT = dict(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")
LIVE_FAST, LIVE_SLOW, LIVE_SIXD = 13, 7, 11  # index of each system's live box in its params


def candidate_alphas(alpha_bp_deg, alpha_min_rad, alpha_max_rad, paper_grid=0):
    """The alphas (rad) the Hamiltonians search: the table breakpoints inside
    [alpha_min, alpha_max] and both ends (exact for the tabulated model), or, with
    paper_grid = n > 0, n evenly spaced values (the paper's 5 x 5 control grid)."""
    if paper_grid:
        return np.linspace(alpha_min_rad, alpha_max_rad, paper_grid)
    bp = np.radians(np.asarray(alpha_bp_deg, float))
    inner = bp[(bp > alpha_min_rad) & (bp < alpha_max_rad)]
    return np.unique(np.concatenate([[alpha_min_rad], inner, [alpha_max_rad]]))


def aero_node_tables(pm, h_nodes, v_nodes, alphas):
    """L/m and D/m (ft/s^2), shape (n_h, n_V, n_alpha), and g (ft/s^2), shape (n_h,), at the
    grid's (h, V) nodes for each candidate alpha; pm is a testbed.pointmass params tuple."""
    n_h, n_v, n_a = len(h_nodes), len(v_nodes), len(alphas)
    lift, drag, g = np.empty((n_h, n_v, n_a)), np.empty((n_h, n_v, n_a)), np.empty(n_h)
    for i, h in enumerate(h_nodes):
        for j, v in enumerate(v_nodes):
            for k, a in enumerate(alphas):
                lift[i, j, k], drag[i, j, k], g[i] = lift_drag_gravity(pm, float(h), float(v), float(a))
    return lift, drag, g


def aero_arrays(pm):
    """The point-mass parameters as plain arrays for compiled system code: (alpha_bp_deg,
    mach_bp, CL, CD, [S/m, runway elevation ft, atmosphere flag])."""
    return (pm.alpha_bp_deg, pm.mach_bp, pm.CL, pm.CD,
            np.array([pm.S_over_m, pm.runway_elevation_ft, float(pm.atmosphere)]))


@nb.njit(**_JIT)
def _exact_lift_drag_gravity(alpha_bp, mach_bp, cl_table, cd_table, consts, h, v, alpha):
    """(L/m, D/m, g) in ft/s^2 from the aero arrays of `aero_arrays`."""
    h_msl = h + consts[1]
    if consts[2] == 0.0:
        rho, a = density_speed_of_sound(h_msl)
    else:
        rho, a = exponential_density_speed_of_sound(h_msl)
    cl, cd = coefficients(alpha, v / a, alpha_bp, mach_bp, cl_table, cd_table)
    q_s_over_m = 0.5 * rho * v * v * consts[0]
    return q_s_over_m * cl, q_s_over_m * cd, gravity_fps2(h_msl)


@nb.njit(**_JIT)
def _ended(x, live):
    """True where the flight has ended: below the runway or outside the flight domain
    (live = [lo_0, hi_0, lo_1, hi_1, ...] per state axis, h's lo being the runway)."""
    for k in range(x.shape[0]):
        if x[k] < live[2 * k] or x[k] > live[2 * k + 1]:
            return True
    return False


@nb.njit(**_JIT)
def _inside(q, live, k):
    """Whether coordinate q of axis k is inside the live box (branch-free, for vector loops)."""
    return (live[2 * k] <= q) & (q <= live[2 * k + 1])


@nb.njit(**_JIT)
def _zero_ended_in_block(size, n, xs, live, out):
    """out[..., j] = 0 at the block's nodes outside the live box along its last two axes (the
    other axes are the block's: checked by the caller); nothing to do, and no pass over the
    block, when its corner nodes are inside (coordinates grow with the node index)."""
    mid, last = xs.shape[0] - 2, xs.shape[0] - 1
    if (_inside(xs[mid, 0], live, mid) & _inside(xs[mid, size - 1], live, mid) & _inside(xs[last, 0], live, last)
            & _inside(xs[last, n - 1], live, last)):
        return
    for j in range(size):
        if not (_inside(xs[mid, j], live, mid) & _inside(xs[last, j], live, last)):
            out[..., j] = 0.0


def live_box(grid, domain_lo, domain_hi):
    """The `_ended` bounds: the flight domain per axis (periodic axes: the grid's span)."""
    out = np.empty(2 * grid.ndim)
    for k in range(grid.ndim):
        out[2 * k], out[2 * k + 1] = (grid.lo[k] - 1.0, grid.hi[k] + 1.0) if grid.periodic[k] else (domain_lo[k], domain_hi[k])
    return out


@nb.njit(**_JIT)
def _physical(xi, s):
    """Grid coordinate to physical (testbed.stretch): s sinh(xi / s), or xi when s = 0."""
    return s * math.sinh(xi / s) if s > 0.0 else xi


@nb.njit(**_JIT)
def _physical_about(xi, s, c):
    """Grid coordinate to physical around a centre c: c + s sinh(xi / s), or xi when s = 0."""
    return c + s * math.sinh(xi / s) if s > 0.0 else xi


@nb.njit(**_JIT)
def _inv_jacobian(xi, s):
    """d(xi)/dq at a grid coordinate: 1 / cosh(xi / s), or 1 when s = 0."""
    return 1.0 / math.cosh(xi / s) if s > 0.0 else 1.0


def inverse_jacobians(grid, axis, s):
    """d(xi)/dq at the nodes of a grid axis with stretch scale s (ft)."""
    return 1.0 / jacobian(grid.coordinate_vectors[axis], s)


@nb.njit(**_JIT)
def _node(x, lo, step, n):
    i = int(math.floor((x - lo) / step + 0.5))
    return min(max(i, 0), n - 1)


# ---------------------------------------------------------------------------------------------
# Fast problem: state (h, V, gamma); controls (alpha, mu); no disturbance (W_h = 0).
# params = (scalars, lift (n_h, n_V, n_a), drag (n_h, n_V, n_a), g (n_h,), alphas (n_a,),
#           alpha_bp, mach_bp, CL, CD, consts, sin_gamma (n_g,), cos_gamma (n_g,),
#           dissipation (n_h, 3, n_V * n_g), live, 1/J_h (n_h,), 1/J_gamma (n_g,))
# scalars = [sign, h_lo, dh, n_h, V_lo, dV, n_V, cos_mu_max, mu_max, gamma_lo, dgamma, n_g, s_h,
#            s_gamma, c_gamma]
# ---------------------------------------------------------------------------------------------

@nb.njit(**_JIT)
def _fast_dynamics(x, u, d, params, out):
    s_h, s_g, c_g = params[0][12], params[0][13], params[0][14]
    h = _physical(x[0], s_h)
    lm, dm, g = _exact_lift_drag_gravity(params[5], params[6], params[7], params[8], params[9], h, x[1], u[0])
    gamma = _physical_about(x[2], s_g, c_g)
    sg, cg = math.sin(gamma), math.cos(gamma)
    out[0] = x[1] * sg * _inv_jacobian(x[0], s_h)
    out[1] = -dm - g * sg
    out[2] = (lm * math.cos(u[1]) - g * cg) / x[1] * _inv_jacobian(x[2], s_g)


@nb.njit(**_JIT)
def _fast_objective(p, v, sg, cg, lm, dm, g, cos_mu):
    return p[0] * v * sg + p[1] * (-dm - g * sg) + p[2] * (lm * cos_mu - g * cg) / v


@nb.njit(**_JIT)
def _fast_hamiltonian(x, p, params):
    if _ended(x, params[LIVE_FAST]):
        return 0.0  # touchdown or failure: the flight has ended
    s = params[0]
    sign, cmax = s[0], s[7]
    i = _node(x[0], s[1], s[2], int(s[3]))
    j = _node(x[1], s[4], s[5], int(s[6]))
    k = _node(x[2], s[9], s[10], int(s[11]))
    lift, drag, g = params[1], params[2], params[3][i]
    v, sg, cg = x[1], params[10][k], params[11][k]
    p_gamma = p[2] * params[15][k]
    # The control picks cos(mu) in [cos(mu_max), 1] to make sign * p_gamma * L cos(mu) largest
    # (L >= 0 for alpha >= 0; a negative lift flips the choice).
    up = sign * p_gamma / v
    best = -1e300
    for a in range(lift.shape[2]):
        lm = lift[i, j, a]
        turn = lm * up
        value = -sign * p[1] * drag[i, j, a] + (turn if turn >= 0.0 else turn * cmax)
        if value > best:
            best = value
    return p[0] * params[14][i] * v * sg - p[1] * g * sg - p_gamma * g * cg / v + sign * best


@nb.njit(**_JIT)
def _fast_dissipation(x, params, k):
    if _ended(x, params[LIVE_FAST]):
        return 0.0
    s = params[0]
    i = _node(x[0], s[1], s[2], int(s[3]))
    j = _node(x[1], s[4], s[5], int(s[6]))
    m = _node(x[2], s[9], s[10], int(s[11]))
    return params[12][i, k, j * int(s[11]) + m]


@nb.njit(**_JIT)
def _fast_block_hamiltonian(idx, count, n, xs, ps, params, work, out):
    """`_fast_hamiltonian` over a block of gamma lines (h fixed, V by line): per line the aero
    tables are fixed, so the search over alphas is the outer loop and the nodes the inner one."""
    live = params[LIVE_FAST]
    if not _inside(xs[0, 0], live, 0):
        out[:count * n] = 0.0
        return
    s = params[0]
    sign, cmax = s[0], s[7]
    i = idx[0]
    lift, drag, g = params[1], params[2], params[3][i]
    sin_g, cos_g, jac_h, jac_g = params[10], params[11], params[14][i], params[15]
    up, best = work[0], work[1]
    for line in range(count):
        j, off = idx[1] + line, line * n
        v = xs[1, off]
        for m in range(n):
            up[off + m] = sign * ps[2, off + m] * jac_g[m] / v
            best[off + m] = -1e300
        for a in range(lift.shape[2]):
            lm, dm = lift[i, j, a], drag[i, j, a]
            for m in range(n):
                turn = lm * up[off + m]
                best[off + m] = max(best[off + m], -sign * ps[1, off + m] * dm + (turn if turn >= 0.0 else turn * cmax))
        for m in range(n):
            p_gamma = ps[2, off + m] * jac_g[m]
            out[off + m] = (ps[0, off + m] * jac_h * v * sin_g[m] - ps[1, off + m] * g * sin_g[m]
                            - p_gamma * g * cos_g[m] / v + sign * best[off + m])
    _zero_ended_in_block(count * n, n, xs, live, out)


@nb.njit(**_JIT)
def _fast_block_dissipation(idx, count, n, xs, params, out):
    """`_fast_dissipation` over a block: contiguous runs of the node table."""
    live = params[LIVE_FAST]
    size = count * n
    if not _inside(xs[0, 0], live, 0):
        out[:, :size] = 0.0
        return
    table = params[12][idx[0]]
    start = idx[1] * n
    for k in range(3):
        out[k, :size] = table[k, start:start + size]
    _zero_ended_in_block(size, n, xs, live, out)


def _fast_dissipation_table(v_nodes, sin_g, cos_g, lift, drag, g, cos_mu_max, inv_jac_h, inv_jac_g):
    """max over the candidate controls of |f_k| at every (h, V, gamma) node, (n_h, 3, n_V * n_g)
    (a block of lines' bounds are contiguous), in grid units (h rate divided by dh/dxi)."""
    v = v_nodes[None, :, None, None]
    sg, cg = sin_g[None, None, :, None], cos_g[None, None, :, None]
    gg = g[:, None, None, None]
    lm, dm = lift[:, :, None, :], drag[:, :, None, :]
    table = np.empty(lift.shape[:2] + (len(sin_g), 3))
    table[..., 0] = np.abs(v[..., 0] * sg[..., 0]) * inv_jac_h[:, None, None]
    table[..., 1] = np.max(np.abs(-dm - gg * sg), axis=-1)
    table[..., 2] = (np.max(np.maximum(np.abs(lm - gg * cg), np.abs(lm * cos_mu_max - gg * cg)) / v, axis=-1)
                     * inv_jac_g[None, None, :])
    return np.ascontiguousarray(table.transpose(0, 3, 1, 2)).reshape(len(g), 3, -1)


@nb.njit(**_JIT)
def _fast_optimal_control(x, p, params, out):
    """Exact aero at any state: the candidate alpha and the bank maximising sign * p.f."""
    s, alphas = params[0], params[4]
    sign, cmax, mu_max = s[0], s[7], s[8]
    gamma = _physical_about(x[2], s[13], s[14])
    v, sg, cg = x[1], math.sin(gamma), math.cos(gamma)
    h = _physical(x[0], s[12])
    q = np.empty(3)  # the physical costate: grid costate over the stretch Jacobians
    q[0] = p[0] * _inv_jacobian(x[0], s[12])
    q[1] = p[1]
    q[2] = p[2] * _inv_jacobian(x[2], s[13])
    best = -1e300
    out[0], out[1] = alphas[0], 0.0
    for k in range(alphas.shape[0]):
        lm, dm, g = _exact_lift_drag_gravity(params[5], params[6], params[7], params[8], params[9], h, v, alphas[k])
        level = sign * q[2] * lm >= 0.0
        value = sign * _fast_objective(q, v, sg, cg, lm, dm, g, 1.0 if level else cmax)
        if value > best:
            best = value
            out[0] = alphas[k]
            out[1] = 0.0 if level else mu_max  # |mu| = mu_max; its side is the slow problem's choice
    return


@nb.njit(**_JIT)
def _no_disturbance(x, p, params, out):
    return


class FastRLV(System):
    """The fast subsystem (h, V, gamma) in ft, ft/s, rad, on a given grid (its h and V
    nodes carry the aero tables); live (see live_box) bounds where the flight goes on,
    the whole grid by default. control_mode "max" for the viability (SUPMIN) form,
    "min" for reach-avoid (the control drives the value down into the target).
    paper_grid = 5 searches the paper's 5 alphas; 0 the exact breakpoint set.
    stretch_h_ft: the h axis is in grid coordinates xi = s asinh(h / s) (0: h itself);
    stretch_gamma_rad = (s, c): the gamma axis is in xi = s asinh((gamma - c) / s)."""

    def __init__(self, pm, grid, alpha_range_rad, mu_max_rad, control_mode="max", paper_grid=0, live=None,
                 stretch_h_ft=0.0, stretch_gamma_rad=(0.0, 0.0)):
        live = live_box(grid, grid.lo, grid.hi) if live is None else np.asarray(live, float)
        alphas = candidate_alphas(pm.alpha_bp_deg, *alpha_range_rad, paper_grid=paper_grid)
        xi_nodes, v_nodes, g_nodes = grid.coordinate_vectors
        lift, drag, g = aero_node_tables(pm, to_physical(xi_nodes, stretch_h_ft), v_nodes, alphas)
        gamma_nodes = to_physical(g_nodes, *stretch_gamma_rad)
        sin_g, cos_g = np.sin(gamma_nodes), np.cos(gamma_nodes)
        inv_jac_h = inverse_jacobians(grid, 0, stretch_h_ft)
        inv_jac_g = inverse_jacobians(grid, 2, stretch_gamma_rad[0])
        diss = _fast_dissipation_table(v_nodes, sin_g, cos_g, lift, drag, g, math.cos(mu_max_rad), inv_jac_h, inv_jac_g)
        sign = 1.0 if control_mode == "max" else -1.0
        scalars = np.array([sign, grid.lo[0], grid.spacing[0], grid.shape[0], grid.lo[1],
                            grid.spacing[1], grid.shape[1], math.cos(mu_max_rad), mu_max_rad,
                            grid.lo[2], grid.spacing[2], grid.shape[2], stretch_h_ft, *stretch_gamma_rad])
        super().__init__(
            name="rlv-fast", ndim=3, n_controls=2, n_disturbances=0, control_mode=control_mode,
            params=(scalars, lift, drag, g, alphas) + aero_arrays(pm) + (sin_g, cos_g, diss, live, inv_jac_h, inv_jac_g),
            parameters=dict(alphas_rad=alphas.tolist(), mu_max_rad=float(mu_max_rad),
                            paper_grid=int(paper_grid), stretch_h_ft=float(stretch_h_ft),
                            stretch_gamma_rad=[float(v) for v in stretch_gamma_rad]),
            dynamics=_fast_dynamics, hamiltonian=_fast_hamiltonian,
            optimal_control=_fast_optimal_control, optimal_disturbance=_no_disturbance,
            dissipation=_fast_dissipation, block_hamiltonian=_fast_block_hamiltonian,
            block_dissipation=_fast_block_dissipation)


# ---------------------------------------------------------------------------------------------
# Slow problem: state (h, x, y, psi); pseudo-controls (V, gamma) from the fast safe set at
# each altitude node, with the turn they allow; disturbance (W_x, W_y) in a box per altitude.
# params = (scalars, combo_v (n_h, m), combo_gamma (n_h, m), combo_turn (n_h, m),
#           n_combos (n_h,), wind (n_h, 4) = [wx_lo, wx_hi, wy_lo, wy_hi], diss (n_h, 4)
#           (physical units), live, 1/J_h (n_h,), 1/J_x (n_x,), 1/J_y (n_y,),
#           V sin(gamma) (n_h, r), V cos(gamma) (n_h, r), cos(psi) (n_psi,), sin(psi) (n_psi,),
#           turn (n_h, r), combo index (n_h, r), r_combos (n_h,))
# scalars = [sign, h_lo, dh, n_h, x_lo, dx, n_x, y_lo, dy, n_y, s_h, s_x, s_y]
# The Hamiltonian searches the r_combos <= n_combos pseudo-controls that can attain it
# (`turn_side_vertices`), tabulated with their V sin(gamma) and V cos(gamma) (ft/s, so that
# the search does no trigonometry) and their index among the combos.
# combo_turn is the largest |psi_dot| (rad/s) the pseudo-control allows; the bank's side
# is closed-form (the sign of p_psi), so it multiplies |p_psi|.
# ---------------------------------------------------------------------------------------------

@nb.njit(**_JIT)
def _slow_dynamics(x, u, d, params, out):
    """u = (V ft/s, gamma rad, psi_dot rad/s) as the pseudo-control; d = (W_x, W_y) ft/s."""
    v, gamma, s = u[0], u[1], params[0]
    out[0] = v * math.sin(gamma) * _inv_jacobian(x[0], s[10])
    out[1] = (v * math.cos(gamma) * math.cos(x[3]) + d[0]) * _inv_jacobian(x[1], s[11])
    out[2] = (v * math.cos(gamma) * math.sin(x[3]) + d[1]) * _inv_jacobian(x[2], s[12])
    out[3] = u[2]


@nb.njit(**_JIT)
def _wind_term(sign, px, py, w):
    """sign * min over the wind box of sign * (p_x W_x + p_y W_y): the disturbance plays
    against the control."""
    return sign * (min(sign * px * w[0], sign * px * w[1]) + min(sign * py * w[2], sign * py * w[3]))


@nb.njit(**_JIT)
def _slow_best(x, p, params):
    """(h node, best sign * control terms, its pseudo-control, physical p_x, p_y)."""
    s = params[0]
    sign = s[0]
    i = _node(x[0], s[1], s[2], int(s[3]))
    ph = p[0] * params[8][i]
    px = p[1] * params[9][_node(x[1], s[4], s[5], int(s[6]))]
    py = p[2] * params[10][_node(x[2], s[7], s[8], int(s[9]))]
    v_sin, v_cos, cturn = params[11], params[12], params[15]
    horizontal = sign * (px * math.cos(x[3]) + py * math.sin(x[3]))
    sph, turn = sign * ph, abs(p[3])
    best, arg = -1e300, 0
    for c in range(int(params[17][i])):
        value = sph * v_sin[i, c] + horizontal * v_cos[i, c] + turn * cturn[i, c]
        if value > best:
            best, arg = value, c
    return i, best, int(params[16][i, arg]), px, py


@nb.njit(**_JIT)
def _slow_hamiltonian(x, p, params):
    if _ended(x, params[LIVE_SLOW]):
        return 0.0  # touchdown or failure: the flight has ended
    if params[4][_node(x[0], params[0][1], params[0][2], int(params[0][3]))] == 0.0:
        return 0.0  # no safe pseudo-control at this height: nothing flies on
    i, best, _arg, px, py = _slow_best(x, p, params)
    sign = params[0][0]
    return sign * best + _wind_term(sign, px, py, params[5][i])


@nb.njit(**_JIT)
def _slow_optimal_control(x, p, params, out):
    i, _best, c, _px, _py = _slow_best(x, p, params)
    sign = params[0][0]
    out[0] = params[1][i, c]
    out[1] = params[2][i, c]
    out[2] = sign * math.copysign(params[3][i, c], p[3])


@nb.njit(**_JIT)
def _worst_wind(x, p, params, out):
    """The wind box corner playing against the control, for the slow and 6D systems (both
    keep [sign, h_lo, dh, n_h] first in params[0] and the wind box (n_h, 4) in params[5])."""
    sign = params[0][0]
    w = params[5][_node(x[0], params[0][1], params[0][2], int(params[0][3]))]
    out[0] = w[0] if sign * p[1] > 0.0 else w[1]
    out[1] = w[2] if sign * p[2] > 0.0 else w[3]


@nb.njit(**_JIT)
def _slow_dissipation(x, params, k):
    if _ended(x, params[LIVE_SLOW]):
        return 0.0
    s = params[0]
    i = _node(x[0], s[1], s[2], int(s[3]))
    if k == 0:
        return params[6][i, 0] * params[8][i]
    if k == 1:
        return params[6][i, 1] * params[9][_node(x[1], s[4], s[5], int(s[6]))]
    if k == 2:
        return params[6][i, 2] * params[10][_node(x[2], s[7], s[8], int(s[9]))]
    return params[6][i, 3]


@nb.njit(**_JIT)
def _slow_block_hamiltonian(idx, count, n, xs, ps, params, work, out):
    """`_slow_hamiltonian` over a block of psi lines (h and x fixed, y by line): the
    pseudo-control table is the block's, so the search over it is the outer loop and the
    whole block the inner one (its per-node coefficients precomputed in work)."""
    s = params[0]
    live, i = params[LIVE_SLOW], idx[0]
    combos, size = int(params[17][i]), count * n
    if combos == 0 or not (_inside(xs[0, 0], live, 0) & _inside(xs[1, 0], live, 1)):
        out[:size] = 0.0
        return
    sign = s[0]
    jac_h, jac_x = params[8][i], params[9][idx[1]]
    cos_psi, sin_psi = params[13], params[14]
    v_sin, v_cos, cturn, w = params[11][i], params[12][i], params[15][i], params[5][i]
    sph, horizontal, turn, best = work[0], work[1], work[2], work[3]
    for line in range(count):
        jac_y, off = params[10][idx[2] + line], line * n
        for m in range(n):
            sph[off + m] = sign * (ps[0, off + m] * jac_h)
            horizontal[off + m] = sign * (ps[1, off + m] * jac_x * cos_psi[m] + ps[2, off + m] * jac_y * sin_psi[m])
            turn[off + m] = abs(ps[3, off + m])
    best[:size] = -1e300
    for c in range(combos):
        a, b, t = v_sin[c], v_cos[c], cturn[c]
        for j in range(size):
            best[j] = max(best[j], sph[j] * a + horizontal[j] * b + turn[j] * t)
    for line in range(count):
        jac_y, off = params[10][idx[2] + line], line * n
        for m in range(n):
            out[off + m] = sign * best[off + m] + _wind_term(sign, ps[1, off + m] * jac_x, ps[2, off + m] * jac_y, w)
    _zero_ended_in_block(size, n, xs, live, out)


@nb.njit(**_JIT)
def _slow_block_dissipation(idx, count, n, xs, params, out):
    """`_slow_dissipation` over a block: constant along each line but for the live box."""
    live, i = params[LIVE_SLOW], idx[0]
    size = count * n
    if not (_inside(xs[0, 0], live, 0) & _inside(xs[1, 0], live, 1)):
        out[:, :size] = 0.0
        return
    d = params[6][i]
    out[0, :size] = d[0] * params[8][i]
    out[1, :size] = d[1] * params[9][idx[1]]
    out[3, :size] = d[3]
    for line in range(count):
        out[2, line * n:(line + 1) * n] = d[2] * params[10][idx[2] + line]
    _zero_ended_in_block(size, n, xs, live, out)


def turn_rate_bound(lift_max, v, gamma, mu_max_rad):
    """The paper's largest |psi_dot| (rad/s): L(alpha_max) sin(mu_max) / (m V cos(gamma)),
    from the largest lift per unit mass lift_max (ft/s^2) at V (ft/s) and gamma (rad)."""
    return lift_max * math.sin(mu_max_rad) / (v * np.cos(gamma))


def hull_vertices(v, gamma, turn):
    """Indices of the pseudo-controls that can be optimal. The slow Hamiltonian's control
    term is linear in (V sin(gamma), V cos(gamma), turn bound), so its optimum over a finite
    set is attained at a vertex of the set's convex hull: the other pseudo-controls are
    dropped, exactly."""
    return hull_indices(np.column_stack([v * np.sin(gamma), v * np.cos(gamma), turn]))


def turn_side_vertices(v, gamma, turn):
    """Indices (sorted) of the pseudo-controls the slow Hamiltonian's search needs: its
    coefficient on the turn bound is |p_psi| >= 0, so its optimum is attained at a hull
    vertex on a facet whose outward normal has a turn component >= 0, and every
    pseudo-control attaining it is such a vertex (at 30^4, 32 of the 60 per altitude). All
    of them when the set is degenerate (fewer than 5 points, or flat)."""
    points = np.column_stack([v * np.sin(gamma), v * np.cos(gamma), turn])
    if len(points) < 5:
        return np.arange(len(points))
    from scipy.spatial import ConvexHull, QhullError  # here: scipy.spatial is 0.35 s of every process's start
    scale = np.abs(points).max(axis=0)  # a positive scaling keeps the normals' signs; Qhull likes unit ranges
    try:
        hull = ConvexHull(points / np.where(scale > 0.0, scale, 1.0))
    except QhullError:
        return np.arange(len(points))
    return np.unique(hull.simplices[hull.equations[:, 2] >= -1e-9])


def hull_indices(points):
    """Indices (sorted) of the vertices of the convex hull of points (n, 3); all of them
    when the set is degenerate (fewer than 5 points, or flat)."""
    if len(points) < 5:
        return np.arange(len(points))
    from scipy.spatial import ConvexHull, QhullError
    try:
        return np.sort(ConvexHull(points).vertices)
    except QhullError:
        return np.arange(len(points))


class SlowRLV(System):
    """The slow subsystem (h, x, y, psi) in ft, ft, ft, rad with psi periodic. combos is a
    list over the grid's h nodes of (V (ft/s), gamma (rad), turn bound (rad/s)) arrays of
    admissible pseudo-controls (reduced to their hull vertices, `hull_vertices`); wind_box
    (n_h, 4) the wind bound at each h node (ft/s); stretch_ft = (s_h, s_x, s_y): the
    stretch scales of the h, x, y grid axes (0: none)."""

    def __init__(self, grid, combos, wind_box, control_mode="max", description="", live=None,
                 stretch_ft=(0.0, 0.0, 0.0)):
        live = live_box(grid, grid.lo, grid.hi) if live is None else np.asarray(live, float)
        n_h = grid.shape[0]
        if len(combos) != n_h or np.shape(wind_box) != (n_h, 4):
            raise ValueError("combos and wind_box need one entry per h node")
        offered = [len(c[0]) for c in combos]
        combos = [tuple(np.asarray(a, float)[hull_vertices(*map(np.asarray, c))] for a in c) for c in combos]
        m = max(1, max(len(c[0]) for c in combos))
        cv, cg, ct = np.zeros((n_h, m)), np.zeros((n_h, m)), np.zeros((n_h, m))
        count = np.zeros(n_h)
        diss = np.zeros((n_h, 4))
        wind_box = np.asarray(wind_box, float)
        for i, (v, gam, turn) in enumerate(combos):
            n = len(v)
            cv[i, :n], cg[i, :n], ct[i, :n], count[i] = v, gam, turn, n
            if n:
                wx, wy = np.max(np.abs(wind_box[i, :2])), np.max(np.abs(wind_box[i, 2:]))
                diss[i] = [np.max(np.abs(v * np.sin(gam))), np.max(v * np.cos(gam)) + wx,
                           np.max(v * np.cos(gam)) + wy, np.max(turn)]
        sign = 1.0 if control_mode == "max" else -1.0
        scalars = np.array([sign, grid.lo[0], grid.spacing[0], n_h, grid.lo[1], grid.spacing[1], grid.shape[1],
                            grid.lo[2], grid.spacing[2], grid.shape[2], *stretch_ft])
        inv_jac = tuple(inverse_jacobians(grid, k, stretch_ft[k]) for k in range(3))
        psi_nodes = grid.coordinate_vectors[3]
        search = [turn_side_vertices(*c) for c in combos]
        r = max(1, max(len(k) for k in search))
        index, s_count = np.zeros((n_h, r)), np.array([len(k) for k in search], float)
        for i, k in enumerate(search):
            index[i, :len(k)] = k
        rows, cols = np.arange(n_h)[:, None], index.astype(int)
        s_v, s_g, s_t = cv[rows, cols], cg[rows, cols], ct[rows, cols]
        super().__init__(
            name="rlv-slow", ndim=4, n_controls=3, n_disturbances=2, control_mode=control_mode,
            params=(scalars, cv, cg, ct, count, wind_box, diss, live) + inv_jac
            + (s_v * np.sin(s_g), s_v * np.cos(s_g), np.cos(psi_nodes), np.sin(psi_nodes), s_t, index, s_count),
            parameters=dict(combos_per_altitude=count.astype(int).tolist(), offered_per_altitude=offered,
                            searched_per_altitude=s_count.astype(int).tolist(),
                            description=description,
                            stretch_ft=[float(v) for v in stretch_ft]),
            dynamics=_slow_dynamics, hamiltonian=_slow_hamiltonian,
            optimal_control=_slow_optimal_control, optimal_disturbance=_worst_wind,
            dissipation=_slow_dissipation, block_hamiltonian=_slow_block_hamiltonian,
            block_dissipation=_slow_block_dissipation)


# ---------------------------------------------------------------------------------------------
# Slow problem marched in height (reach-avoid): every slow pseudo-control descends, so the
# height h is a clock. Per foot of descent, with the pseudo-control (V, gamma) and a turn
# psi_dot held, the state (x, y, psi) moves by
#   dpsi/ds = omega = psi_dot / sink,   dx/ds = cot cos(psi) + W_x / sink,
#   dy/ds = cot sin(psi) + W_y / sink,   cot = V cos(gamma) / sink, sink = -V sin(gamma),
# s being the height above the runway (ft), so over a band of height ds the motion is
# closed-form (a circular arc plus the wind's drift). `glide_band` is one semi-Lagrangian
# step of the game over one band: V_new(x) = min over controls of max over the wind
# box's corners of V_old(end of the arc), V_old interpolated (trilinear) on the (x, y, psi)
# grid. It is used instead of an Eulerian scheme because the touchdown box is a few cells
# wide and is carried hundreds of cells by the march: Lax-Friedrichs dissipation, set by
# the fastest pseudo-control (cot up to about 30), smeared it away within 20 ft.
# ---------------------------------------------------------------------------------------------

@nb.njit(**_JIT)
def _grid_index(q, s, lo, step, n):
    """(cell index, fraction) of physical coordinate q on a stretched axis (s: stretch
    scale, 0 = none) with nodes lo + i step, clamped to the axis."""
    xi = s * math.asinh(q / s) if s > 0.0 else q
    f = (xi - lo) / step
    if f <= 0.0:
        return 0, 0.0
    if f >= n - 1:
        return n - 2, 1.0
    i = int(f)
    return i, f - i


@nb.njit(**_JIT)
def _periodic_cell(psi, lo, step, n):
    """(cell index, the next one, fraction) of angle psi rad on a periodic axis of n nodes
    lo + i step."""
    f = (psi - lo) / step
    f -= n * math.floor(f / n)
    k = min(int(f), n - 1)
    return k, (k + 1) % n, f - k


@nb.njit(**_JIT)
def _trilinear(v, x, y, psi, axes):
    """V at physical (x ft, y ft, psi rad); axes = [s_x, x_lo, dx, n_x, s_y, y_lo, dy, n_y,
    psi_lo, dpsi, n_psi]; psi periodic."""
    i, fx = _grid_index(x, axes[0], axes[1], axes[2], int(axes[3]))
    j, fy = _grid_index(y, axes[4], axes[5], axes[6], int(axes[7]))
    k, k1, fp = _periodic_cell(psi, axes[8], axes[9], int(axes[10]))
    c00 = v[i, j, k] + fp * (v[i, j, k1] - v[i, j, k])
    c01 = v[i, j + 1, k] + fp * (v[i, j + 1, k1] - v[i, j + 1, k])
    c10 = v[i + 1, j, k] + fp * (v[i + 1, j, k1] - v[i + 1, j, k])
    c11 = v[i + 1, j + 1, k] + fp * (v[i + 1, j + 1, k1] - v[i + 1, j + 1, k])
    c0 = c00 + fy * (c01 - c00)
    c1 = c10 + fy * (c11 - c10)
    return c0 + fx * (c1 - c0)


@nb.njit(cache=True, parallel=True, error_model="numpy")
def glide_band(v_old, xs, ys, psis, axes, cot, omega, inv_sink, wind, ds, constraint, out):
    """One band of the height march: out[i, j, k] = max(constraint, min over pseudo-controls
    c and turn sides of max over wind corners of V_old at the arc's end after descending ds
    ft). xs, ys, psis: the nodes' physical coordinates (ft, ft, rad); cot, omega (rad/ft,
    the largest turn), inv_sink (s/ft) per pseudo-control; wind = [wx_lo, wx_hi, wy_lo,
    wy_hi] ft/s."""
    n_x, n_y, n_p = v_old.shape
    for i in nb.prange(n_x):
        for j in range(n_y):
            for k in range(n_p):
                if constraint[i, j, k] > 0.0:  # outside the domain: the flight has ended
                    out[i, j, k] = v_old[i, j, k]
                    continue
                x0, y0, p0 = xs[i], ys[j], psis[k]
                s0, c0 = math.sin(p0), math.cos(p0)
                best = 1e300
                for c in range(cot.shape[0]):
                    for side in range(-1, 2):
                        if side != 0 and omega[c] == 0.0:
                            continue
                        w = side * omega[c]
                        p1 = p0 + w * ds
                        if w != 0.0:
                            dx = cot[c] * (math.sin(p1) - s0) / w
                            dy = -cot[c] * (math.cos(p1) - c0) / w
                        else:
                            dx, dy = cot[c] * c0 * ds, cot[c] * s0 * ds
                        worst = -1e300
                        for a in range(2):
                            for b in range(2):
                                val = _trilinear(v_old, x0 + dx + wind[a] * inv_sink[c] * ds,
                                                 y0 + dy + wind[2 + b] * inv_sink[c] * ds, p1, axes)
                                worst = max(worst, val)
                        best = min(best, worst)
                out[i, j, k] = max(best, constraint[i, j, k])


# ---------------------------------------------------------------------------------------------
# Direct 6D: state (h, x, y, V, gamma, psi); controls (alpha, mu); disturbance (W_x, W_y).
# params = (scalars, lift (n_h, n_V, n_a), drag, g (n_h,), alphas, wind (n_h, 4),
#           alpha_bp, mach_bp, CL, CD, consts, live, 1/J_h (n_h,), 1/J_x (n_x,), 1/J_y (n_y,))
# scalars = [sign, h_lo, dh, n_h, V_lo, dV, n_V, mu_max, cos_mu_max, sin_mu_max, tan_mu_max,
#            x_lo, dx, n_x, y_lo, dy, n_y, s_h, s_x, s_y]
# ---------------------------------------------------------------------------------------------

@nb.njit(**_JIT)
def _sixd_dynamics(x, u, d, params, out):
    s = params[0]
    h = _physical(x[0], s[17])
    lm, dm, g = _exact_lift_drag_gravity(params[6], params[7], params[8], params[9], params[10], h, x[3], u[0])
    sg, cg = math.sin(x[4]), math.cos(x[4])
    v = x[3]
    out[0] = v * sg * _inv_jacobian(x[0], s[17])
    out[1] = (v * cg * math.cos(x[5]) + d[0]) * _inv_jacobian(x[1], s[18])
    out[2] = (v * cg * math.sin(x[5]) + d[1]) * _inv_jacobian(x[2], s[19])
    out[3] = -dm - g * sg
    out[4] = (lm * math.cos(u[1]) - g * cg) / v
    out[5] = lm * math.sin(u[1]) / (v * cg)


@nb.njit(**_JIT)
def _bank_best(a, b, cmax, smax, tmax):
    """max over |mu| <= mu_max of a cos(mu) + b sin(mu), and the maximising mu (rad)."""
    if a > 0.0 and abs(b) <= a * tmax:
        return math.sqrt(a * a + b * b), math.atan2(b, a)
    mu = math.copysign(math.acos(cmax), b) if b != 0.0 else math.acos(cmax)
    return a * cmax + abs(b) * smax, mu


@nb.njit(**_JIT)
def _sixd_best(x, p, params):
    s = params[0]
    sign, cmax, smax, tmax = s[0], s[8], s[9], s[10]
    i = _node(x[0], s[1], s[2], int(s[3]))
    j = _node(x[3], s[4], s[5], int(s[6]))
    lift, drag, g = params[1], params[2], params[3][i]
    v = x[3]
    sg, cg = math.sin(x[4]), math.cos(x[4])
    a, b = sign * p[4] / v, sign * p[5] / (v * cg)
    up, mu_up = _bank_best(a, b, cmax, smax, tmax)          # for L > 0
    down, mu_down = _bank_best(-a, -b, cmax, smax, tmax)    # for L < 0: L * min = -|L| * max(-.)
    best, arg = -1e300, 0
    for k in range(lift.shape[2]):
        lm = lift[i, j, k]
        value = -sign * p[3] * drag[i, j, k] + (lm * up if lm >= 0.0 else -lm * down)
        if value > best:
            best, arg = value, k
    mu = mu_up if lift[i, j, arg] >= 0.0 else mu_down
    ph = p[0] * params[12][i]
    px = p[1] * params[13][_node(x[1], s[11], s[12], int(s[13]))]
    py = p[2] * params[14][_node(x[2], s[14], s[15], int(s[16]))]
    rest = (ph * v * sg + px * v * cg * math.cos(x[5]) + py * v * cg * math.sin(x[5])
            - p[3] * g * sg - p[4] * g * cg / v)
    return i, best, arg, mu, rest + _wind_term(sign, px, py, params[5][i])


@nb.njit(**_JIT)
def _sixd_hamiltonian(x, p, params):
    if _ended(x, params[LIVE_SIXD]):
        return 0.0  # touchdown or failure: the flight has ended
    _i, best, _arg, _mu, rest = _sixd_best(x, p, params)
    return rest + params[0][0] * best


@nb.njit(**_JIT)
def _sixd_optimal_control(x, p, params, out):
    """The grid-node optimum's alpha and bank (the Hamiltonian's own choice)."""
    _i, _best, arg, mu, _rest = _sixd_best(x, p, params)
    out[0] = params[4][arg]
    out[1] = mu


@nb.njit(**_JIT)
def _sixd_dissipation(x, params, k):
    if _ended(x, params[LIVE_SIXD]):
        return 0.0
    s = params[0]
    i = _node(x[0], s[1], s[2], int(s[3]))
    j = _node(x[3], s[4], s[5], int(s[6]))
    v, sg, cg = x[3], math.sin(x[4]), math.cos(x[4])
    if k == 0:
        return abs(v * sg) * params[12][i]
    w = params[5][i]
    if k == 1:
        return (v * cg * abs(math.cos(x[5])) + max(abs(w[0]), abs(w[1]))) * params[13][_node(x[1], s[11], s[12], int(s[13]))]
    if k == 2:
        return (v * cg * abs(math.sin(x[5])) + max(abs(w[2]), abs(w[3]))) * params[14][_node(x[2], s[14], s[15], int(s[16]))]
    lift, drag, g = params[1], params[2], params[3][i]
    bound = 0.0
    for a in range(lift.shape[2]):
        lm = lift[i, j, a]
        if k == 3:
            bound = max(bound, abs(drag[i, j, a] + g * sg))
        elif k == 4:
            bound = max(bound, abs(lm - g * cg) / v, abs(lm * s[8] - g * cg) / v)
        else:
            bound = max(bound, abs(lm) * s[9] / (v * cg))
    return bound


@nb.njit(**_JIT)
def _sixd_block_live(xs, live):
    """Whether a block's fixed axes (h, x, y, V) are inside the live box."""
    return _inside(xs[0, 0], live, 0) & _inside(xs[1, 0], live, 1) & _inside(xs[2, 0], live, 2) & _inside(xs[3, 0], live, 3)


@nb.njit(**_JIT)
def _sixd_block_hamiltonian(idx, count, n, xs, ps, params, work, out):
    """`_sixd_hamiltonian` over a block of psi lines (h, x, y, V fixed, gamma by line): the
    aero tables are the block's, so the search over alphas is the outer loop and the whole
    block the inner one (each node's best bank for positive and negative lift in work)."""
    live, s = params[LIVE_SIXD], params[0]
    size = count * n
    if not _sixd_block_live(xs, live):
        out[:size] = 0.0
        return
    sign, cmax, smax, tmax = s[0], s[8], s[9], s[10]
    i, j = idx[0], idx[3]
    lift, drag, g, w = params[1], params[2], params[3][i], params[5][i]
    jac_h, jac_x, jac_y = params[12][i], params[13][idx[1]], params[14][idx[2]]
    v = xs[3, 0]
    up, down, best = work[0], work[1], work[2]
    for m in range(size):
        cg = math.cos(xs[4, m])
        a, b = sign * ps[4, m] / v, sign * ps[5, m] / (v * cg)
        up[m] = _bank_best(a, b, cmax, smax, tmax)[0]
        down[m] = _bank_best(-a, -b, cmax, smax, tmax)[0]
        best[m] = -1e300
    for k in range(lift.shape[2]):
        lm, dm = lift[i, j, k], drag[i, j, k]
        if lm >= 0.0:
            for m in range(size):
                best[m] = max(best[m], -sign * ps[3, m] * dm + lm * up[m])
        else:
            for m in range(size):
                best[m] = max(best[m], -sign * ps[3, m] * dm + -lm * down[m])
    for m in range(size):
        sg, cg = math.sin(xs[4, m]), math.cos(xs[4, m])
        ph, px, py = ps[0, m] * jac_h, ps[1, m] * jac_x, ps[2, m] * jac_y
        rest = (ph * v * sg + px * v * cg * math.cos(xs[5, m]) + py * v * cg * math.sin(xs[5, m])
                - ps[3, m] * g * sg - ps[4, m] * g * cg / v)
        out[m] = rest + _wind_term(sign, px, py, w) + sign * best[m]
    _zero_ended_in_block(size, n, xs, live, out)


@nb.njit(**_JIT)
def _sixd_block_dissipation(idx, count, n, xs, params, out):
    """`_sixd_dissipation` over a block: the V, gamma and psi bounds (a search over alphas)
    once per gamma line, the h, x, y bounds per node."""
    live, s = params[LIVE_SIXD], params[0]
    size = count * n
    if not _sixd_block_live(xs, live):
        out[:, :size] = 0.0
        return
    i, j = idx[0], idx[3]
    lift, drag, g, w = params[1], params[2], params[3][i], params[5][i]
    jac_h, jac_x, jac_y = params[12][i], params[13][idx[1]], params[14][idx[2]]
    v = xs[3, 0]
    wx, wy = max(abs(w[0]), abs(w[1])), max(abs(w[2]), abs(w[3]))
    for line in range(count):
        off = line * n
        sg, cg = math.sin(xs[4, off]), math.cos(xs[4, off])
        b3 = b4 = b5 = 0.0
        for a in range(lift.shape[2]):
            lm = lift[i, j, a]
            b3 = max(b3, abs(drag[i, j, a] + g * sg))
            b4 = max(b4, abs(lm - g * cg) / v, abs(lm * s[8] - g * cg) / v)
            b5 = max(b5, abs(lm) * s[9] / (v * cg))
        for m in range(off, off + n):
            out[0, m] = abs(v * sg) * jac_h
            out[1, m] = (v * cg * abs(math.cos(xs[5, m])) + wx) * jac_x
            out[2, m] = (v * cg * abs(math.sin(xs[5, m])) + wy) * jac_y
            out[3, m], out[4, m], out[5, m] = b3, b4, b5
    _zero_ended_in_block(size, n, xs, live, out)


class SixDRLV(System):
    """The full point-mass model (h, x, y, V, gamma, psi) in ft, ft, ft, ft/s, rad, rad,
    psi periodic, on a given grid; wind_box (n_h, 4) the wind bound at each h node;
    stretch_ft = (s_h, s_x, s_y): the stretch scales of the h, x, y grid axes (0: none)."""

    def __init__(self, pm, grid, alpha_range_rad, mu_max_rad, wind_box, control_mode="max", live=None,
                 stretch_ft=(0.0, 0.0, 0.0)):
        live = live_box(grid, grid.lo, grid.hi) if live is None else np.asarray(live, float)
        alphas = candidate_alphas(pm.alpha_bp_deg, *alpha_range_rad)
        h_nodes = to_physical(grid.coordinate_vectors[0], stretch_ft[0])
        lift, drag, g = aero_node_tables(pm, h_nodes, grid.coordinate_vectors[3], alphas)
        sign = 1.0 if control_mode == "max" else -1.0
        scalars = np.array([sign, grid.lo[0], grid.spacing[0], grid.shape[0], grid.lo[3], grid.spacing[3],
                            grid.shape[3], mu_max_rad, math.cos(mu_max_rad), math.sin(mu_max_rad),
                            math.tan(mu_max_rad), grid.lo[1], grid.spacing[1], grid.shape[1], grid.lo[2],
                            grid.spacing[2], grid.shape[2], *stretch_ft])
        inv_jac = tuple(inverse_jacobians(grid, k, stretch_ft[k]) for k in range(3))
        super().__init__(
            name="rlv-6d", ndim=6, n_controls=2, n_disturbances=2, control_mode=control_mode,
            params=(scalars, lift, drag, g, alphas, np.asarray(wind_box, float)) + aero_arrays(pm) + (live,) + inv_jac,
            parameters=dict(alphas_rad=alphas.tolist(), mu_max_rad=float(mu_max_rad),
                            stretch_ft=[float(v) for v in stretch_ft]),
            dynamics=_sixd_dynamics, hamiltonian=_sixd_hamiltonian,
            optimal_control=_sixd_optimal_control, optimal_disturbance=_worst_wind,
            dissipation=_sixd_dissipation, block_hamiltonian=_sixd_block_hamiltonian,
            block_dissipation=_sixd_block_dissipation)
