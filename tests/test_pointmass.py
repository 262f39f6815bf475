"""The point-mass model: aero lookups as JSBSim does them, the corrected equations, the
vectorised kernel and the RK4 integrator."""

import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from testbed.aero import coefficients
from testbed.atmosphere import density_speed_of_sound, gravity_fps2
from testbed.errors import InputError
from testbed.pointmass import (derivatives, lift_drag_gravity, make_params, rhs, rhs_batch, rk4_held,
                               rk4_step, simulate)
from testbed.units import RAD_PER_DEG as D2R
from testbed.vehicle import default_vehicle_path, load_vehicle

os.environ.setdefault("JSBSIM_DEBUG", "0")
import jsbsim  # noqa: E402

VEHICLE = load_vehicle()
P = make_params(VEHICLE)


def _lookup(alpha_deg, mach):
    v = VEHICLE
    return coefficients(alpha_deg * D2R, mach, v.alpha_bp_deg, v.mach_bp, v.CL, v.CD)


def _random_states(rng, n):
    states = np.column_stack([
        rng.uniform(0.0, 35000.0, n), rng.uniform(-1e4, 1e4, n), rng.uniform(-1e4, 1e4, n),
        rng.uniform(250.0, 510.0, n), rng.uniform(-1.0, 1.0, n), rng.uniform(-math.pi, math.pi, n)])
    controls = np.column_stack([rng.uniform(0.0, 20.0 * D2R, n), rng.uniform(-1.0, 1.0, n)])
    winds = rng.uniform(-60.0, 60.0, (n, 2))
    return states, controls, winds


# --- aero tables ---------------------------------------------------------------------

def test_lookup_equals_the_table_at_nodes():
    v = VEHICLE
    for i, a in enumerate(v.alpha_bp_deg):
        for j, m in enumerate(v.mach_bp):
            cl, cd = _lookup(a, m)
            assert cl == pytest.approx(v.CL[i, j], abs=1e-15)
            assert cd == pytest.approx(v.CD[i, j], abs=1e-15)


def test_lookup_is_clamped_outside_the_table():
    v = VEHICLE
    for j, m in enumerate(v.mach_bp):
        assert _lookup(40.0, m) == _lookup(25.0, m)       # alpha 40 deg -> the 25 deg row
        assert _lookup(-30.0, m) == _lookup(-5.0, m)
        np.testing.assert_allclose(_lookup(40.0, m), (v.CL[-1, j], v.CD[-1, j]), rtol=1e-15)
    for i, a in enumerate(v.alpha_bp_deg):
        assert _lookup(a, 0.1) == _lookup(a, 0.2)         # Mach 0.1 -> the 0.2 column
        assert _lookup(a, 1.5) == _lookup(a, 0.9)
        np.testing.assert_allclose(_lookup(a, 0.1), (v.CL[i, 0], v.CD[i, 0]), rtol=1e-15)
    assert _lookup(40.0, 0.1) == (v.CL[-1, 0], v.CD[-1, 0])


@settings(max_examples=200, deadline=None)
@given(st.floats(-40.0, 60.0), st.floats(0.0, 2.0))
def test_lookup_is_bilinear_between_the_cell_corners(alpha_deg, mach):
    v = VEHICLE
    a = min(max(alpha_deg, v.alpha_bp_deg[0]), v.alpha_bp_deg[-1])
    m = min(max(mach, v.mach_bp[0]), v.mach_bp[-1])
    i = min(np.searchsorted(v.alpha_bp_deg, a, side="right") - 1, v.alpha_bp_deg.size - 2)
    j = min(np.searchsorted(v.mach_bp, m, side="right") - 1, v.mach_bp.size - 2)
    fa = (a - v.alpha_bp_deg[i]) / (v.alpha_bp_deg[i + 1] - v.alpha_bp_deg[i])
    fm = (m - v.mach_bp[j]) / (v.mach_bp[j + 1] - v.mach_bp[j])
    w = np.array([[(1 - fa) * (1 - fm), (1 - fa) * fm], [fa * (1 - fm), fa * fm]])
    for table, value in zip((v.CL, v.CD), _lookup(alpha_deg, mach)):
        assert value == pytest.approx(np.sum(w * table[i:i + 2, j:j + 2]), abs=1e-12)


def test_lookup_matches_jsbsim_tables():
    fdm = jsbsim.FGFDMExec(str(default_vehicle_path().parents[2]), None)
    assert fdm.load_model("rlv")
    v = VEHICLE
    for alpha_deg, mach in [(3.0, 0.3), (-10.0, 0.1), (40.0, 0.95), (16.0, 0.5), (7.3, 0.77),
                            (23.5, 0.85), (0.0, 0.2), (12.0, 0.6)]:
        fdm["ic/h-sl-ft"] = 10000.0
        fdm["ic/mach"] = mach
        fdm["ic/alpha-deg"] = alpha_deg
        assert fdm.run_ic()
        ours = coefficients(fdm["aero/alpha-rad"], fdm["velocities/mach"], v.alpha_bp_deg,
                            v.mach_bp, v.CL, v.CD)
        theirs = (fdm["aero/coefficient/CL"], fdm["aero/coefficient/CD"])
        np.testing.assert_allclose(ours, theirs, rtol=1e-13, atol=1e-15)


# --- equations of motion -------------------------------------------------------------

def test_lift_and_drag_from_independent_numbers():
    """At a table node: L/m = rho V^2 S C_L / (2 m) with rho from the atmosphere, V = M a."""
    h, i, j = 12000.0, 6, 1                     # alpha 10 deg, Mach 0.4
    rho, a = density_speed_of_sound(h)
    V = VEHICLE.mach_bp[j] * a
    q_s_m = 0.5 * rho * V * V * VEHICLE.S_ft2 / VEHICLE.mass_slug  # mass: test_vehicle
    l_m, d_m, g = lift_drag_gravity(P, h, V, VEHICLE.alpha_bp_deg[i] * D2R)
    assert l_m == pytest.approx(q_s_m * VEHICLE.CL[i, j], rel=1e-12)
    assert d_m == pytest.approx(q_s_m * VEHICLE.CD[i, j], rel=1e-12)
    assert g == gravity_fps2(h)


def test_gamma_dot_sign_follows_lift_against_weight():
    h, alpha = 5000.0, 8.0 * D2R
    speeds = np.linspace(200.0, 700.0, 51)
    for V in speeds:
        l_m, _, g = lift_drag_gravity(P, h, V, alpha)
        gamma_dot = rhs(P, np.array([h, 0.0, 0.0, V, 0.0, 0.0]), alpha, 0.0, 0.0, 0.0)[4]
        assert np.sign(gamma_dot) == np.sign(l_m - g)
        assert gamma_dot == pytest.approx((l_m - g) / V, rel=1e-12)
    # both signs occur over this speed range
    signs = {np.sign(rhs(P, np.array([h, 0, 0, V, 0, 0.0]), alpha, 0, 0, 0)[4]) for V in speeds}
    assert signs == {-1.0, 1.0}


def test_level_turn_rate():
    h, V, alpha = 3000.0, 380.0, 9.0 * D2R
    l_m, _, g = lift_drag_gravity(P, h, V, alpha)
    for bank_deg in (-60.0, -20.0, 0.0, 30.0, 60.0):
        mu = bank_deg * D2R
        d = rhs(P, np.array([h, 0.0, 0.0, V, 0.0, 0.3]), alpha, mu, 0.0, 0.0)
        assert d[5] == pytest.approx(l_m * math.sin(mu) / V, rel=1e-12, abs=1e-15)
        assert np.sign(d[5]) == np.sign(bank_deg)        # positive bank turns right
        assert d[4] == pytest.approx((l_m * math.cos(mu) - g) / V, rel=1e-12)


def test_energy_rate_is_drag_power_in_calm_air():
    rng = np.random.default_rng(7)
    states, controls, _ = _random_states(rng, 200)
    for s, (alpha, mu) in zip(states, controls):
        d = rhs(P, s, alpha, mu, 0.0, 0.0)
        _, d_m, g = lift_drag_gravity(P, s[0], s[3], alpha)
        assert s[3] * d[3] + g * d[0] == pytest.approx(-d_m * s[3], rel=1e-10)


def test_wind_moves_the_ground_track_only():
    rng = np.random.default_rng(8)
    states, controls, winds = _random_states(rng, 100)
    for s, (alpha, mu), (wx, wy) in zip(states, controls, winds):
        d = rhs(P, s, alpha, mu, wx, wy)
        calm = rhs(P, s, alpha, mu, 0.0, 0.0)
        V, gamma, psi = s[3], s[4], s[5]
        assert d[1] - V * math.cos(gamma) * math.cos(psi) == pytest.approx(wx, abs=1e-9)
        assert d[2] - V * math.cos(gamma) * math.sin(psi) == pytest.approx(wy, abs=1e-9)
        np.testing.assert_array_equal(d[[0, 3, 4, 5]], calm[[0, 3, 4, 5]])


def test_vectorised_equals_scalar():
    rng = np.random.default_rng(9)
    states, controls, winds = _random_states(rng, 2000)
    batch = rhs_batch(P, states, controls, winds)
    single = np.array([rhs(P, s, c[0], c[1], w[0], w[1])
                       for s, c, w in zip(states, controls, winds)])
    np.testing.assert_allclose(batch, single, rtol=1e-12, atol=1e-12)


def test_runway_elevation_and_atmosphere_option():
    high = make_params(VEHICLE, runway_elevation_ft=4000.0)
    alpha = 6.0 * D2R
    assert lift_drag_gravity(high, 1000.0, 400.0, alpha) == lift_drag_gravity(P, 5000.0, 400.0, alpha)
    expo = make_params(VEHICLE, atmosphere="exponential")
    h = 22730.0   # where the fit is furthest below the standard atmosphere, about -6 %
    l_exp, d_exp, _ = lift_drag_gravity(expo, h, 400.0, alpha)
    l_std, d_std, _ = lift_drag_gravity(P, h, 400.0, alpha)
    ratio = 0.0023769 * math.exp(-3.46e-5 * h) / density_speed_of_sound(h)[0]
    assert l_exp / l_std == pytest.approx(ratio, rel=1e-12)
    assert d_exp / d_std == pytest.approx(ratio, rel=1e-12)
    assert ratio < 0.95
    with pytest.raises(InputError, match="atmosphere is 'isa'"):
        make_params(VEHICLE, atmosphere="isa")


# --- integrator ----------------------------------------------------------------------

S0 = np.array([8000.0, -20000.0, 500.0, 420.0, -0.12, 0.1])


def test_rk4_is_fourth_order():
    controls = (9.0 * D2R, 25.0 * D2R)
    _, ref = simulate(P, S0, controls, (-20.0, 8.0), dt=0.01, t_end=20.0)
    errors = [abs(simulate(P, S0, controls, (-20.0, 8.0), dt=dt, t_end=20.0)[1][-1, 0]
                  - ref[-1, 0]) for dt in (0.2, 0.1)]
    assert 12.0 < errors[0] / errors[1] < 20.0   # 2^4 = 16 as dt -> 0


def test_callable_and_constant_inputs_agree_and_time_ends_at_t_end():
    controls, wind = (7.0 * D2R, -10.0 * D2R), (-15.0, 4.0)
    t, a = simulate(P, S0, controls, wind, dt=0.3, t_end=10.0)
    _, b = simulate(P, S0, lambda t, s: controls, lambda t, s: wind, dt=0.3, t_end=10.0)
    assert t[-1] == 10.0 and t.size == 35 and np.all(np.diff(t) > 0)
    np.testing.assert_array_equal(a, b)
    step = rk4_step(P, S0, controls[0], controls[1], wind[0], wind[1], 0.3)
    np.testing.assert_array_equal(a[1], step)


def test_energy_balance_along_a_trajectory():
    """V^2/2 + Phi(h), Phi the potential of g(h), falls by the integral of D V / m."""
    t, s = simulate(P, S0, (10.0 * D2R, 30.0 * D2R), (0.0, 0.0), dt=0.01, t_end=30.0)
    r = 20925646.0
    energy = 0.5 * s[:, 3] ** 2 + 32.174 * r * s[:, 0] / (r + s[:, 0])
    drag_power = np.array([lift_drag_gravity(P, x[0], x[3], 10.0 * D2R)[1] * x[3] for x in s])
    lost = np.sum(0.5 * (drag_power[1:] + drag_power[:-1]) * np.diff(t))
    assert energy[0] - energy[-1] == pytest.approx(lost, rel=1e-6)
    assert lost > 0.1 * energy[0]       # a real glide, not a trivial one


def _equations(p, state, alpha, bank, wx, wy):
    """The module docstring's equations in Python, from lift_drag_gravity (the aero lookup
    with the alpha cell located at every call): the reference for the held-controls path."""
    h, _x, _y, V, gamma, psi = (float(v) for v in state)
    lift, drag, g = lift_drag_gravity(p, h, V, alpha)
    return (V * math.sin(gamma), V * math.cos(gamma) * math.cos(psi) + wx, V * math.cos(gamma) * math.sin(psi) + wy,
            -drag - g * math.sin(gamma), (lift * math.cos(bank) - g * math.cos(gamma)) / V,
            lift * math.sin(bank) / (V * math.cos(gamma)))


def _classical_rk4(p, state, alpha, bank, wx, wy, dt):
    k1 = np.array(_equations(p, state, alpha, bank, wx, wy))
    k2 = np.array(_equations(p, state + 0.5 * dt * k1, alpha, bank, wx, wy))
    k3 = np.array(_equations(p, state + 0.5 * dt * k2, alpha, bank, wx, wy))
    k4 = np.array(_equations(p, state + dt * k3, alpha, bank, wx, wy))
    return state + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def test_the_held_controls_path_is_the_equations_and_rk4_bit_for_bit():
    """derivatives, rk4_step and rk4_held locate the aero tables' alpha cell and take the
    bank's cos and sin once while the controls are held (pointmass.held_controls); their
    results must be the plain equations' and the classical RK4's exactly, and rk4_held's n
    steps the n rk4_steps chained."""
    rng = np.random.default_rng(31)
    states, controls, winds = _random_states(rng, 300)
    controls[:40, 0] = rng.uniform(-10.0, 30.0, 40) * D2R  # beyond the table's alpha ends too
    for s, (alpha, bank), (wx, wy) in zip(states, controls, winds):
        got = derivatives(P, s[0], s[3], s[4], s[5], alpha, bank, wx, wy)
        assert got == _equations(P, s, alpha, bank, wx, wy)
        step = rk4_step(P, s, alpha, bank, wx, wy, 0.05)
        np.testing.assert_array_equal(step, _classical_rk4(P, s, alpha, bank, wx, wy, 0.05))
        chained = s
        for _ in range(6):
            chained = rk4_step(P, chained, alpha, bank, wx, wy, 0.5)
        np.testing.assert_array_equal(rk4_held(P, s, alpha, bank, wx, wy, 0.5, 6), chained)


def test_simulate_rejects_bad_arguments():
    with pytest.raises(ValueError, match="dt and t_end must be positive"):
        simulate(P, S0, (0.1, 0.0), dt=0.0, t_end=1.0)
    with pytest.raises(ValueError, match="got shape"):
        simulate(P, S0[:3], (0.1, 0.0), dt=0.1, t_end=1.0)
