"""The terminal march with gamma a state (testbed.energy_terminal): its band model against
the point mass flown in time with the safety controller's flight-path law, and its band
kernel against a plain min-max."""

import math

import numpy as np
import pytest

from testbed import energy_slow as es
from testbed import energy_terminal as et
from testbed.pointmass import alpha_for_lift, lift_drag_gravity, rk4_step
from testbed.units import FPS_PER_KT


@pytest.fixture(scope="module")
def problem(tmp_path_factory):
    from conftest import COARSE_SCENARIO
    from testbed import envelope, scenario
    path = tmp_path_factory.mktemp("terminal") / "s.toml"
    path.write_text(COARSE_SCENARIO)
    return envelope.Problem.from_scenario(scenario.load(path))


@pytest.mark.parametrize("lo_deg, nodes", [(-11.5, 8), (-25.0, 17), (-10.0, 7)])
def test_the_gamma_axis_runs_from_the_scenarios_angle_to_its_top_with_minus_10_on_a_node(lo_deg, nodes):
    lo, step, n = et.gamma_axis(lo_deg)
    axis_deg = np.degrees(lo + step * np.arange(n))
    assert n == nodes
    np.testing.assert_allclose(axis_deg[[0, -1]], [lo_deg, et.GAMMA_HI_DEG], atol=1e-12)
    assert np.min(np.abs(axis_deg + 10.0)) < 1e-12


def _fly_in_time(pm, h0, v0, gamma0, gamma_c, mu, ds, alpha_range, dt=0.002):
    """The point mass (pointmass.rk4_step) flown down ds ft with the controller's law
    (testbed.safety: lift (V k (gamma_c - gamma) + g cos gamma) / cos mu, alpha through
    the C_L table, clipped to its box), in calm air: (V, gamma, heading change, time,
    ground track) at h0 - ds, interpolated to that height."""
    s = np.array([h0, 0.0, 0.0, v0, gamma0, 0.0])
    t = 0.0
    while True:
        g = lift_drag_gravity(pm, s[0], s[3], 0.0)[2]
        want = (s[3] * et.GAMMA_GAIN_PER_S * (gamma_c - s[4]) + g * math.cos(s[4])) / math.cos(mu)
        alpha = alpha_for_lift(pm, s[0], s[3], want, *alpha_range)
        nxt = rk4_step(pm, s, alpha, mu, 0.0, 0.0, dt)
        if nxt[0] <= h0 - ds:
            f = (s[0] - (h0 - ds)) / (s[0] - nxt[0])
            end = s + f * (nxt - s)
            return end[3], end[4], end[5], t + f * dt, math.hypot(end[1], end[2])
        s, t = nxt, t + dt


@pytest.mark.parametrize("v_kt, gamma0_deg, gamma_c_deg, mu_deg, ds", [
    (190.0, -10.0, -3.0, 0.0, 20.0),   # a flare's pull-up
    (200.0, -2.5, -7.0, 0.0, 40.0),    # a push-over
    (180.0, -5.5, -5.5, 30.0, 40.0),   # held, turning
    (210.0, -11.5, -1.0, 0.0, 20.0),   # the hardest pull-up on the axis
])
def test_the_band_model_is_the_point_mass_flown_with_the_controllers_law(problem, v_kt, gamma0_deg, gamma_c_deg,
                                                                          mu_deg, ds):
    pm, d = problem.point_mass(), problem.domain
    h0, v0, g0, gc, mu = 60.0, v_kt * FPS_PER_KT, math.radians(gamma0_deg), math.radians(gamma_c_deg), math.radians(mu_deg)
    air = et.band_air(pm, h0, ds)
    ok, v1, g1, dpsi, t1, track = et.descend(pm, air, ds, v0, g0, gc, mu, d.min_alpha_rad, d.max_alpha_rad, 1.0, 1e4)
    assert ok
    v_ref, g_ref, psi_ref, t_ref, track_ref = _fly_in_time(pm, h0, v0, g0, gc, mu, ds, (d.min_alpha_rad, d.max_alpha_rad))
    # the march's midpoint rule in height against a fine RK4 in time: a few per cent of
    # each band's change, far below what a free gamma switch ignores
    assert v1 == pytest.approx(v_ref, abs=0.3)
    assert math.degrees(g1) == pytest.approx(math.degrees(g_ref), abs=0.15)
    assert t1 == pytest.approx(t_ref, rel=0.03)
    assert track == pytest.approx(track_ref, rel=0.03)
    assert math.degrees(dpsi) == pytest.approx(math.degrees(psi_ref), abs=0.2)
    if gamma0_deg != gamma_c_deg:  # gamma moves toward the target and does not reach it in one thin band
        assert (g1 - g0) * (gc - g0) > 0.0 and abs(g1 - g0) < abs(gc - g0)


def test_the_pull_up_lands_the_touchdown_further_than_holding_the_dive(problem):
    """From -10 deg at 20 ft the target -3 deg is not reached by the runway: the sink
    there is the one gamma got to, so the band that ends on the runway refuses it where a
    free switch would have flown -3 deg."""
    pm, d, t = problem.point_mass(), problem.domain, problem.touchdown
    v0 = 190.0 * FPS_PER_KT
    air = et.band_air(pm, 20.0, 20.0)
    good, ve, ge, *_rest = et.band_step(pm, air, 20.0, 20.0, v0, math.radians(-10.0), math.radians(-3.0), 0.0,
                                        d.min_alpha_rad, d.max_alpha_rad, d.min_speed_fps, d.max_speed_fps, True,
                                        t.max_sink_fps, problem.spec["wings_level_below_ft"])
    assert ge < math.radians(-4.0)
    assert -ve * math.sin(ge) > t.max_sink_fps and not good
    good, ve, ge, *_rest = et.band_step(pm, air, 20.0, 20.0, v0, math.radians(-3.0), math.radians(-3.0), 0.0,
                                        d.min_alpha_rad, d.max_alpha_rad, d.min_speed_fps, d.max_speed_fps, True,
                                        t.max_sink_fps, problem.spec["wings_level_below_ft"])
    assert good


def _brute_band(v_old, xs, ys, psis, axes, ok, v_end, g_end, dpsi, t_band, track, wind, constraint):
    """glide_band written plainly: every control, side and wind corner, direct trigonometry."""
    n_x, n_y, n_p, n_v, n_g = v_old.shape
    out = np.empty_like(v_old)
    for i in range(n_x):
        for j in range(n_y):
            for k in range(n_p):
                if constraint[i, j, k] > 0.0:
                    out[i, j, k] = v_old[i, j, k]
                    continue
                for l in range(n_v):
                    for m in range(n_g):
                        best = math.inf
                        for c in range(ok.shape[2]):
                            if not ok[l, m, c]:
                                continue
                            turn = dpsi[l, m, c]
                            for side in ((0,) if turn == 0.0 else (-1, 1)):
                                p1 = psis[k] + side * turn
                                if side == 0:
                                    x1 = xs[i] + track[l, m, c] * math.cos(psis[k])
                                    y1 = ys[j] + track[l, m, c] * math.sin(psis[k])
                                else:
                                    r = track[l, m, c] / (side * turn)
                                    x1 = xs[i] + r * (math.sin(p1) - math.sin(psis[k]))
                                    y1 = ys[j] - r * (math.cos(p1) - math.cos(psis[k]))
                                worst = max(et.quad5(v_old, x1 + wx * t_band[l, m, c], y1 + wy * t_band[l, m, c], p1,
                                                     v_end[l, m, c], g_end[l, m, c], axes)
                                            for wx in wind[:2] for wy in wind[2:])
                                best = min(best, worst)
                        best = es.OUTSIDE if best == math.inf else best
                        out[i, j, k, l, m] = max(best, constraint[i, j, k])
    return out


def test_the_band_kernel_is_the_plain_minimax():
    rng = np.random.default_rng(3)
    n_x, n_y, n_p, n_v, n_g, n_c = 6, 5, 8, 3, 4, 5
    xs, ys = np.linspace(-600.0, 400.0, n_x), np.linspace(-300.0, 300.0, n_y)
    psis = np.linspace(-math.pi, math.pi, n_p, endpoint=False)
    axes = np.array([0.0, xs[0], xs[1] - xs[0], n_x, 0.0, ys[0], ys[1] - ys[0], n_y, psis[0], psis[1] - psis[0], n_p,
                     250.0, 20.0, n_v, -0.2, 0.05, n_g])
    v_old = rng.normal(size=(n_x, n_y, n_p, n_v, n_g))
    ok = rng.random((n_v, n_g, n_c)) < 0.8
    v_end = 250.0 + 40.0 * rng.random((n_v, n_g, n_c))
    g_end = -0.2 + 0.15 * rng.random((n_v, n_g, n_c))
    dpsi = np.where(rng.random((n_v, n_g, n_c)) < 0.5, 0.0, 0.3 * rng.random((n_v, n_g, n_c)))
    t_band, track = 1.0 + rng.random((n_v, n_g, n_c)), 100.0 + 300.0 * rng.random((n_v, n_g, n_c))
    wind = np.array([-8.0, 5.0, -4.0, 6.0])
    constraint = np.where(rng.random((n_x, n_y, n_p)) < 0.1, 0.5, -2.0 + rng.random((n_x, n_y, n_p)))
    out = np.empty_like(v_old)
    et.glide_band(v_old, xs, ys, psis, axes, ok, v_end, g_end, dpsi, t_band, track, wind, constraint, out)
    expected = _brute_band(v_old, xs, ys, psis, axes, ok, v_end, g_end, dpsi, t_band, track, wind, constraint)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)


def test_the_wings_level_height_is_the_scenarios_in_both_marches(problem):
    """[envelope] wings_level_below_ft reaches both band models: a band from 60 to 40 ft
    may bank with the limit at 20 ft and may not with it at 50 ft, in the 4-D march
    (energy_slow.band_tables) and the terminal one (energy_terminal.band_tables); wings
    level stays admissible either way."""
    from testbed.queries import lookup_args

    pm, d, t = problem.point_mass(), problem.domain, problem.touchdown
    gammas, mus = es.controls()
    v_nodes = np.array([190.0, 205.0]) * FPS_PER_KT
    g_nodes = np.radians([-5.0, -3.0])
    air = et.band_air(pm, 60.0, 20.0)
    limits = (d.min_alpha_rad, d.max_alpha_rad, d.min_speed_fps, d.max_speed_fps, False, t.max_sink_fps)
    banked = mus > 0.0
    for wings_level_ft, may_bank in ((20.0, True), (50.0, False)):
        ok = et.band_tables(pm, air, 60.0, 20.0, v_nodes, g_nodes, gammas, mus, *limits, wings_level_ft)[0]
        assert ok[..., banked].any() == may_bank and ok[..., ~banked].any()
    # the 4-D march's admissibility also asks for the fast basin: an everywhere-inside fast value
    fast = _everywhere_inside_fast_value(problem)
    fmaps = np.array([0.0, 0.0, 0.0])
    for wings_level_ft, may_bank in ((20.0, True), (50.0, False)):
        ok = es.band_tables(pm, lookup_args(fast), fmaps, 60.0, 20.0, v_nodes, gammas, mus, *limits, wings_level_ft)[0]
        assert ok[:, banked].any() == may_bank and ok[:, ~banked].any()


def _everywhere_inside_fast_value(problem):
    """A fast (h, V, gamma) value function that is -1 (inside) everywhere on a small grid
    covering the domain's speeds and flight-path angles."""
    import reach
    d = problem.domain
    grid = reach.Grid([0.0, d.min_speed_fps, -0.6], [4000.0, d.max_speed_fps, 0.3], (4, 4, 4))
    return reach.ValueFunction(grid, -np.ones(grid.shape), dict(set="V <= 0"))


# A low domain whose every band has gamma a state ([envelope] gamma_state_below_ft at its
# ceiling), on a gamma axis from -16 deg: the configuration of scenarios/quickstart-6d.toml
# (the whole value 6-D), on grids small enough for a test
WHOLE_6D = """\
name = "whole-6d"
[flight_domain]
max_altitude_ft = 600.0
min_x_ft = -6000.0
max_x_ft = 2000.0
max_abs_y_ft = 3000.0
[envelope]
slow_speed_axis = true
gamma_state_below_ft = 600.0
gamma_state_min_deg = -16.0
wings_level_below_ft = 20.0
long_margin_ft = 0.0
heading_margin_deg = 0.0
fast_grid = [13, 13, 13]
slow_grid = [9, 25, 19, 36]
position_stretch_ft = 200.0
"""


def test_a_march_with_gamma_a_state_up_to_the_ceiling_is_6d_on_the_scenarios_axis(tmp_path):
    """Every stored level is a terminal (6-D) level, on the axis the scenario asks for; the
    value is not empty (a final 50 ft up, 900 ft short, reads inside), and a glide steeper than the
    axis reads outside, while the same state on the axis's steepest node does not."""
    from testbed import energy_read, envelope, scenario
    path = tmp_path / "whole.toml"
    path.write_text(WHOLE_6D)
    problem = envelope.Problem.from_scenario(scenario.load(path))
    env, _file, _loaded = envelope.compute_or_load(problem, tmp_path / "cache", progress=lambda _m: None)
    term = env.terminal
    assert term.metadata["levels_ft"] == env.slow.metadata["levels_ft"][-len(term.metadata["levels_ft"]):]
    assert term.metadata["levels_ft"][-1] == pytest.approx(600.0)
    assert tuple(term.metadata["gamma_axis_rad"]) == et.gamma_axis(-16.0) and term.values.shape[-1] == 11
    args = envelope.energy_read_args(env)

    def reading(h, x, v_kt, gamma_deg):
        state = np.array([[h, x, 0.0, v_kt * FPS_PER_KT, math.radians(gamma_deg), 0.0]])
        return energy_read.reads(state, *args)[0]  # -value: positive inside
    assert reading(50.0, -900.0, 190.0, -3.0) > 0.0  # measured 0.094 (this grid holds 0.02 % of the domain)
    assert reading(500.0, -3000.0, 200.0, -16.0) > -es.OUTSIDE  # the default axis ends at -11.5 deg
    assert reading(500.0, -3000.0, 200.0, -17.0) <= -es.OUTSIDE
