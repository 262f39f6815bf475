"""The 6-state point-mass glider model (flat earth, zero thrust), with the corrected
equations of the paper (ERRATA.md):

    h'     = V sin(gamma)
    x'     = V cos(gamma) cos(psi) + W_x
    y'     = V cos(gamma) sin(psi) + W_y
    V'     = -D/m - g sin(gamma)
    gamma' = (L/m cos(mu) - g cos(gamma)) / V
    psi'   = L/m sin(mu) / (V cos(gamma))

State (h, x, y, V, gamma, psi) in ft, ft, ft, ft/s, rad, rad: h is the height above the
runway, x and y ground positions in the runway frame; V, gamma and psi are air-relative
(airspeed, air-path angle, heading of the air-relative velocity from +x towards +y).
Controls: angle of attack alpha and wind-axis bank mu (rad; positive bank turns right,
raising psi). Wind (W_x, W_y) in ft/s in the runway frame, the direction the air moves
towards; no vertical wind. The wind-gradient terms that altitude-varying wind adds to V'
and gamma' are dropped, as in the paper. L = q S C_L(alpha, M), D = q S C_D(alpha, M),
q = rho V^2 / 2, M = V / a; rho, a and g are taken at h + runway elevation (above sea
level). Valid for V > 0 and |gamma| < 90 deg.

The kernels take a `PointMassParams` (a named tuple of floats and arrays, built once by
`make_params`) so that other compiled code, such as the reachability Hamiltonians, can
call them directly.
"""

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from testbed.aero import (alpha_cell, alpha_for_lift_coefficient, coefficients, coefficients_for_lift,
                         coefficients_in_cell)
from testbed.atmosphere import (density_speed_of_sound, exponential_density_speed_of_sound,
                                gravity_fps2)
from testbed.errors import InputError

US1976, EXPONENTIAL = 0, 1
ATMOSPHERES = {"us1976": US1976, "exponential": EXPONENTIAL}


class PointMassParams(NamedTuple):
    """S_over_m: reference area over mass (ft^2/slug); aero tables as in Vehicle;
    runway_elevation_ft: runway height above sea level (ft); atmosphere: a value of
    ATMOSPHERES."""

    S_over_m: float
    alpha_bp_deg: np.ndarray
    mach_bp: np.ndarray
    CL: np.ndarray
    CD: np.ndarray
    runway_elevation_ft: float
    atmosphere: int


def make_params(vehicle, runway_elevation_ft=0.0, atmosphere="us1976") -> PointMassParams:
    """Parameters of the point-mass model of `vehicle` (a testbed.vehicle.Vehicle) over a
    runway at runway_elevation_ft (ft above sea level), with the "us1976" standard
    atmosphere or the paper's "exponential" density fit."""
    if atmosphere not in ATMOSPHERES:
        raise InputError(f"atmosphere is {atmosphere!r}, expected one of {sorted(ATMOSPHERES)}")
    if not math.isfinite(runway_elevation_ft):
        raise InputError(f"runway_elevation_ft is {runway_elevation_ft}, expected a finite number")
    return PointMassParams(
        S_over_m=vehicle.S_ft2 / vehicle.mass_slug,
        alpha_bp_deg=np.ascontiguousarray(vehicle.alpha_bp_deg, dtype=np.float64),
        mach_bp=np.ascontiguousarray(vehicle.mach_bp, dtype=np.float64),
        CL=np.ascontiguousarray(vehicle.CL, dtype=np.float64),
        CD=np.ascontiguousarray(vehicle.CD, dtype=np.float64),
        runway_elevation_ft=float(runway_elevation_ft),
        atmosphere=ATMOSPHERES[atmosphere],
    )


@nb.njit(cache=True)
def _air(p, h_msl):
    """(density slug/ft^3, speed of sound ft/s) at h_msl (ft) in the params' atmosphere."""
    if p.atmosphere == US1976:
        return density_speed_of_sound(h_msl)
    return exponential_density_speed_of_sound(h_msl)


@nb.njit(cache=True)
def air_at(p, h):
    """(density slug/ft^3, speed of sound ft/s, gravity ft/s^2) at height h (ft above the
    runway): what lift_drag_in and alpha_for_lift_in need, for callers that evaluate many
    airspeeds or controls at one height."""
    h_msl = h + p.runway_elevation_ft
    rho, a = _air(p, h_msl)
    return rho, a, gravity_fps2(h_msl)


@nb.njit(cache=True)
def lift_drag_in(p, rho, a, V, alpha):
    """(L/m, D/m) in ft/s^2 in air of density rho (slug/ft^3) and speed of sound a (ft/s)
    at airspeed V (ft/s) and angle of attack alpha (rad)."""
    cl, cd = coefficients(alpha, V / a, p.alpha_bp_deg, p.mach_bp, p.CL, p.CD)
    return _per_mass(p, rho, V, cl, cd)


@nb.njit(cache=True)
def _per_mass(p, rho, V, cl, cd):
    """(L/m, D/m) in ft/s^2 of the coefficients cl, cd at airspeed V (ft/s) in air of
    density rho (slug/ft^3)."""
    q_s_over_m = 0.5 * rho * V * V * p.S_over_m
    return q_s_over_m * cl, q_s_over_m * cd


@nb.njit(cache=True)
def lift_drag_gravity(p, h, V, alpha):
    """(L/m, D/m, g), all in ft/s^2, at height h (ft above the runway), airspeed V (ft/s)
    and angle of attack alpha (rad)."""
    rho, a, g = air_at(p, h)
    lift, drag = lift_drag_in(p, rho, a, V, alpha)
    return lift, drag, g


@nb.njit(cache=True)
def alpha_for_lift_in(p, rho, a, V, lift_per_mass, alpha_lo, alpha_hi):
    """alpha_for_lift in air of density rho (slug/ft^3) and speed of sound a (ft/s)."""
    cl = lift_per_mass / (0.5 * rho * V * V * p.S_over_m)
    alpha = alpha_for_lift_coefficient(cl, V / a, p.alpha_bp_deg, p.mach_bp, p.CL)
    return min(max(alpha, alpha_lo), alpha_hi)


@nb.njit(cache=True)
def lift_drag_for_lift_in(p, rho, a, V, lift_per_mass, alpha_lo, alpha_hi):
    """(L/m, D/m) in ft/s^2 at the angle of attack alpha_for_lift_in gives: the lift asked
    for where alpha_lo..alpha_hi (rad) can give it, with its drag. lift_drag_in at
    alpha_for_lift_in's alpha, to rounding, in half the time (aero.coefficients_for_lift)."""
    q_s_over_m = 0.5 * rho * V * V * p.S_over_m
    cl, cd = coefficients_for_lift(lift_per_mass / q_s_over_m, V / a, alpha_lo, alpha_hi, p.alpha_bp_deg, p.mach_bp,
                                   p.CL, p.CD)
    return q_s_over_m * cl, q_s_over_m * cd


@nb.njit(cache=True)
def alpha_for_lift(p, h, V, lift_per_mass, alpha_lo, alpha_hi):
    """The angle of attack (rad, clipped to [alpha_lo, alpha_hi]) that gives lift per unit
    mass lift_per_mass (ft/s^2) at height h (ft above the runway) and airspeed V (ft/s):
    C_L inverted through the tables at this Mach number."""
    rho, a = _air(p, h + p.runway_elevation_ft)
    return alpha_for_lift_in(p, rho, a, V, lift_per_mass, alpha_lo, alpha_hi)


@nb.njit(cache=True)
def derivatives(p, h, V, gamma, psi, alpha, bank, wx, wy):
    """(h', x', y', V', gamma', psi') in ft/s, ft/s, ft/s, ft/s^2, rad/s, rad/s. x and y
    do not enter the dynamics, so they are not arguments. No allocation: for kernels."""
    return derivatives_held(p, held_controls(p, alpha, bank), h, V, gamma, psi, wx, wy)


@nb.njit(cache=True)
def held_controls(p, alpha, bank):
    """What the derivatives take from the controls alpha and bank (rad) alone: the aero
    tables' alpha cell and cos, sin of the bank, computed once while the controls are held
    (the four stages of an RK4 step, a look-ahead's steps)."""
    i, fi = alpha_cell(alpha, p.alpha_bp_deg)
    return i, fi, math.cos(bank), math.sin(bank)


@nb.njit(cache=True)
def derivatives_held(p, held, h, V, gamma, psi, wx, wy):
    """derivatives at the controls of held (held_controls), bit for bit."""
    i, fi, cos_bank, sin_bank = held
    rho, a, g = air_at(p, h)
    cl, cd = coefficients_in_cell(i, fi, V / a, p.mach_bp, p.CL, p.CD)
    l_m, d_m = _per_mass(p, rho, V, cl, cd)
    sg, cg = math.sin(gamma), math.cos(gamma)
    v_cg = V * cg
    return (V * sg,
            v_cg * math.cos(psi) + wx,
            v_cg * math.sin(psi) + wy,
            -d_m - g * sg,
            (l_m * cos_bank - g * cg) / V,
            l_m * sin_bank / v_cg)


@nb.njit(cache=True)
def rhs(p, state, alpha, bank, wx, wy):
    """d(state)/dt as a new (6,) array, for state (h, x, y, V, gamma, psi)."""
    out = np.empty(6)
    out[0], out[1], out[2], out[3], out[4], out[5] = derivatives(
        p, state[0], state[3], state[4], state[5], alpha, bank, wx, wy)
    return out


@nb.njit(cache=True, parallel=True)
def rhs_batch(p, states, controls, winds):
    """d(state)/dt for each row of states (n, 6), with per-row controls (n, 2) = (alpha,
    bank) and winds (n, 2) = (W_x, W_y); returns (n, 6)."""
    n = states.shape[0]
    out = np.empty((n, 6))
    for k in nb.prange(n):
        out[k, 0], out[k, 1], out[k, 2], out[k, 3], out[k, 4], out[k, 5] = derivatives(
            p, states[k, 0], states[k, 3], states[k, 4], states[k, 5],
            controls[k, 0], controls[k, 1], winds[k, 0], winds[k, 1])
    return out


@nb.njit(cache=True)
def rk4_step(p, state, alpha, bank, wx, wy, dt):
    """One classical Runge-Kutta step of dt seconds with controls and wind held: a new (6,)
    state, rk4_held's one step (its result is its only allocation)."""
    return rk4_held(p, state, alpha, bank, wx, wy, dt, 1)


@nb.njit(cache=True)
def rk4_held(p, state, alpha, bank, wx, wy, dt, steps):
    """`steps` RK4 steps of dt seconds with the controls and wind held: a new (6,) state,
    rk4_step's repeated bit for bit, the controls' part of the derivatives computed once
    (held_controls) and one allocation (the controller's look-ahead)."""
    held = held_controls(p, alpha, bank)
    h, x, y, V, gamma, psi = state[0], state[1], state[2], state[3], state[4], state[5]
    for _ in range(steps):
        h, x, y, V, gamma, psi = rk4_scalars(p, held, h, x, y, V, gamma, psi, wx, wy, dt)
    out = np.empty(6)
    out[0], out[1], out[2], out[3], out[4], out[5] = h, x, y, V, gamma, psi
    return out


@nb.njit(cache=True)
def rk4_scalars(p, held, h, x, y, V, gamma, psi, wx, wy, dt):
    """One classical RK4 step of dt seconds of the state (h, x, y, V, gamma, psi) as
    scalars, at the controls of held (held_controls) and the wind held: the new state as
    a tuple, nothing allocated (the controller's predictions take 12 to 18 steps a
    decision)."""
    half = 0.5 * dt
    a1, b1, c1, d1, e1, f1 = derivatives_held(p, held, h, V, gamma, psi, wx, wy)
    a2, b2, c2, d2, e2, f2 = derivatives_held(p, held, h + half * a1, V + half * d1, gamma + half * e1,
                                              psi + half * f1, wx, wy)
    a3, b3, c3, d3, e3, f3 = derivatives_held(p, held, h + half * a2, V + half * d2, gamma + half * e2,
                                              psi + half * f2, wx, wy)
    a4, b4, c4, d4, e4, f4 = derivatives_held(p, held, h + dt * a3, V + dt * d3, gamma + dt * e3, psi + dt * f3,
                                              wx, wy)
    w = dt / 6.0
    return (h + w * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
            x + w * (b1 + 2.0 * b2 + 2.0 * b3 + b4),
            y + w * (c1 + 2.0 * c2 + 2.0 * c3 + c4),
            V + w * (d1 + 2.0 * d2 + 2.0 * d3 + d4),
            gamma + w * (e1 + 2.0 * e2 + 2.0 * e3 + e4),
            psi + w * (f1 + 2.0 * f2 + 2.0 * f3 + f4))


@nb.njit(cache=True)
def midpoint_scalars(p, held, h, x, y, V, gamma, psi, wx, wy, dt):
    """One explicit midpoint (second-order Runge-Kutta) step of dt seconds, as rk4_scalars:
    two evaluations of the derivatives where RK4 takes four. For the controller's lead
    prediction (testbed.safety.predict), whose attitude held over each step is a
    first-order approximation of the attitude loop's motion: there RK4's extra stages
    buy nothing (0.6 s ahead in 0.05 s steps, both 0.079 deg of gamma from a reference
    flown in 0.0005 s steps, benchmarks/prediction_accuracy.py)."""
    half = 0.5 * dt
    a1, b1, c1, d1, e1, f1 = derivatives_held(p, held, h, V, gamma, psi, wx, wy)
    a2, b2, c2, d2, e2, f2 = derivatives_held(p, held, h + half * a1, V + half * d1, gamma + half * e1,
                                              psi + half * f1, wx, wy)
    return h + dt * a2, x + dt * b2, y + dt * c2, V + dt * d2, gamma + dt * e2, psi + dt * f2


@nb.njit(cache=True)
def _rk4_constant(p, state0, alpha, bank, wx, wy, steps):
    states = np.empty((steps.shape[0] + 1, 6))
    states[0] = state0
    for k in range(steps.shape[0]):
        states[k + 1] = rk4_step(p, states[k], alpha, bank, wx, wy, steps[k])
    return states


def simulate(params, state0, controls, wind=(0.0, 0.0), dt=0.05, t_end=10.0):
    """Fixed-step RK4 from state0 over [0, t_end] s in steps of dt s (the last one
    shortened to end at t_end). controls is (alpha, bank) in rad, or a function
    (t, state) -> (alpha, bank); wind is (W_x, W_y) in ft/s, or a function
    (t, state) -> (W_x, W_y). Functions are sampled at the start of each step and held
    over it. Returns (t (n+1,), states (n+1, 6))."""
    if not (dt > 0.0 and t_end > 0.0):
        raise ValueError(f"dt and t_end must be positive, got dt={dt}, t_end={t_end}")
    n = math.ceil(t_end / dt - 1e-9)
    t = np.minimum(np.arange(n + 1) * dt, t_end)
    t[-1] = t_end
    steps = np.diff(t)
    state0 = np.asarray(state0, dtype=np.float64)
    if state0.shape != (6,):
        raise ValueError(f"state0 must be (h, x, y, V, gamma, psi), got shape {state0.shape}")
    if not callable(controls) and not callable(wind):
        return t, _rk4_constant(params, state0, float(controls[0]), float(controls[1]),
                                float(wind[0]), float(wind[1]), steps)
    states = np.empty((n + 1, 6))
    states[0] = state0
    for k in range(n):
        alpha, bank = controls(t[k], states[k]) if callable(controls) else controls
        wx, wy = wind(t[k], states[k]) if callable(wind) else wind
        states[k + 1] = rk4_step(params, states[k], float(alpha), float(bank),
                                 float(wx), float(wy), steps[k])
    return t, states
