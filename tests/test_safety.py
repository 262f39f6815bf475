"""The safety controller (testbed.safety) over a coarse reach-avoid envelope of a small,
low-ceiling scenario: its margin against the envelope's, take-over and hand-back with
hysteresis, the command where each of the flare limit, the fast margin and the slow
margin binds, the worst wind against the slow value read as the envelope reads it
(testbed.queries.slow_value), the sign conventions, and the 6D path on a synthetic 6D
value function."""

import math

import numba as nb
import numpy as np
import pytest

import reach
from testbed import envelope, queries, scenario
from testbed.pointmass import derivatives, lift_drag_gravity
from testbed.rlv_systems import SlowRLV
from testbed.safety import GAMMA_GAIN_PER_S, Policy, SafetyController, optimal_command, predict
from testbed.stretch import jacobian, to_physical

from conftest import decide_against_the_rule

SCENARIO = """
name = "safety-test"
[flight_domain]
max_altitude_ft = 1000.0
min_x_ft = -5000.0
max_x_ft = 1000.0
max_abs_y_ft = 1200.0
[envelope]
slow_speed_axis = false
formulation = "reach-avoid"
fast_grid = [19, 19, 19]
slow_grid = [11, 15, 13, 12]
scheme = "weno5"
position_stretch_ft = 300.0
"""


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    folder = tmp_path_factory.mktemp("safety")
    path = folder / "safety.toml"
    path.write_text(SCENARIO + f'[vehicle]\nfolder = "{scenario.PROJECT_ROOT / "aircraft" / "rlv"}"\n')
    problem = envelope.Problem.from_scenario(scenario.load(path))
    env, _path, _loaded = envelope.compute_or_load(problem, folder / "cache", progress=lambda message: None)
    return env, problem, Policy(env, problem)


def _states(problem, rng, n):
    """Random states inside the flight domain (ft, ft/s, rad)."""
    d = problem.domain
    lo = [0.0, d.min_x_ft, -d.max_abs_y_ft, d.min_speed_fps, math.radians(-30.0), -math.pi]
    hi = [d.max_altitude_ft, d.max_x_ft, d.max_abs_y_ft, d.max_speed_fps, math.radians(15.0), math.pi]
    return rng.uniform(lo, hi, (n, 6))


def _approach_states(problem, rng, n):
    """Random states low on the approach (ft, ft/s, rad), descending, heading about down
    the runway: where the slow margin is good enough for the fast margin or the flare limit
    to bind on this coarse envelope."""
    d = problem.domain
    lo = [0.0, -2000.0, -200.0, d.min_speed_fps, math.radians(-40.0), -0.2]
    hi = [300.0, 0.0, 200.0, d.max_speed_fps, math.radians(-5.0), 0.2]
    return rng.uniform(lo, hi, (n, 6))


def _slow_read(env):
    """The arguments testbed.queries reads the marched slow value with, from the envelope's
    public parts: (lookup arrays, levels ft, [s_h, s_x, s_y], wind altitudes ft, bounds)."""
    stretch, table = env.meta["stretch"], env.meta["wind_bound_table"]
    levels = to_physical(env.slow.grid.coordinate_vectors[0], *stretch["h"])
    return (queries.lookup_args(env.slow), levels, np.array([stretch[k][0] for k in ("h", "x", "y")]),
            np.array(table["altitude_ft"], float), np.array(table["bounds"], float))


def _physical_gradient(env, vf, state, names):
    """Gradient of vf's interpolant (with its margin sign) in physical units at a state,
    axes `names` of (h, x, y, V, gamma, psi)."""
    index = [("h", "x", "y", "V", "gamma", "psi").index(n) for n in names]
    point = env.grid_state(state, gamma="gamma" in names and vf is env.fast)[index]
    grad = vf.gradient(point)
    stretch = env.meta["stretch"]
    for k, name in enumerate(names):
        key = "fast_h" if name == "h" and vf is env.fast else name
        if key in stretch and (name != "gamma" or vf is env.fast):
            grad[k] /= jacobian(point[k], stretch[key][0])
    sign = 1.0 if vf.metadata["set"] == "V >= 0" else -1.0
    return sign * grad, index


def _rate(env, vf, names, state, pm, alpha, bank, wind=(0.0, 0.0)):
    """d(margin of vf)/dt along the point-mass model under (alpha, bank) and the wind."""
    grad, index = _physical_gradient(env, vf, state, names)
    f = np.array(derivatives(pm, state[0], state[3], state[4], state[5], alpha, bank, *wind))
    return float(grad @ f[index])


FAST, SLOW, SIXD = ("h", "V", "gamma"), ("h", "x", "y", "psi"), ("h", "x", "y", "V", "gamma", "psi")


def test_margin_is_the_envelopes(setup):
    env, problem, policy = setup
    states = _states(problem, np.random.default_rng(1), 500)
    states[:20, 0] = 5000.0  # above the grid: NaN, as Envelope.margin says
    margins = np.array([policy.evaluate(s)[2] for s in states])
    expected = env.margin(states)
    np.testing.assert_array_equal(np.isnan(margins), np.isnan(expected))
    # a descending state's slow margin is read where its flight path meets the level below,
    # which may lie off the grid (NaN); a level or climbing state is read where it is
    level = states[:, 4] > -queries.MIN_DESCENT_RAD
    assert np.isnan(margins[:20]).all() and not np.isnan(margins[20:][level[20:]]).any()
    assert level[20:].sum() >= 50 and (~np.isnan(margins[20:])).sum() >= 400
    finite = ~np.isnan(expected)
    np.testing.assert_allclose(margins[finite], expected[finite], rtol=0, atol=1e-12)


def _best_state(env, problem, n=4000):
    states = _states(problem, np.random.default_rng(2), n)
    margins = env.margin(states)
    return states[np.nanargmax(margins)], float(np.nanmax(margins))


def test_nominal_passes_deep_inside(setup):
    env, problem, _policy = setup
    state, best = _best_state(env, problem)  # the threshold is set below it: the test needs no inside on this grid
    controller = SafetyController(env, problem, margin=best - 0.05, hysteresis=0.02)
    for t in range(5):
        alpha, bank, intervening, margin = controller.decide(float(t), state, 0.123, -0.456)
        assert (alpha, bank, intervening) == (0.123, -0.456, False) and margin == pytest.approx(best)
    assert controller.interventions == []


def test_below_the_margin_the_command_is_optimal(setup):
    env, problem, _policy = setup
    controller = SafetyController(env, problem, margin=0.05, hysteresis=0.02)
    states = _states(problem, np.random.default_rng(3), 200)
    outside = states[env.margin(states) < 0.05][:10]
    assert len(outside) == 10
    for k, state in enumerate(outside):
        alpha, bank, intervening, margin = controller.decide(float(k), state, 0.123, -0.456)
        assert intervening and margin < 0.05
        assert (alpha, bank) == optimal_command(env, problem, state, "decomposition")
        assert problem.domain.min_alpha_rad <= alpha <= problem.domain.max_alpha_rad
        assert abs(bank) <= problem.domain.max_bank_rad + 1e-12
    assert controller.interventions == [(0.0, None)]  # one take-over, still going on


def test_off_the_grid_the_controller_takes_over(setup):
    env, problem, _policy = setup
    controller = SafetyController(env, problem, margin=-10.0, hysteresis=0.0)  # would pass anything on the grid
    state = np.array([5000.0, -3000.0, 0.0, 350.0, -0.1, 0.0])
    alpha, bank, intervening, margin = controller.decide(0.0, state, 0.1, 0.0)
    assert intervening and math.isnan(margin) and math.isfinite(alpha) and math.isfinite(bank)


def test_hysteresis_does_not_chatter(setup):
    env, problem, _policy = setup
    states = _states(problem, np.random.default_rng(4), 400)
    margins = env.margin(states)
    order = np.argsort(margins)
    a, b, c = (states[order[int(q * (len(order) - 1))]] for q in (0.2, 0.5, 0.8))
    ma, mb, mc = env.margin(np.array([a, b, c]))
    assert ma < mb < mc
    threshold = 0.5 * (ma + mb)
    controller = SafetyController(env, problem, margin=threshold, hysteresis=0.5 * (mb + mc) - threshold)
    flown = [(c, False), (a, True), (b, True), (b, True), (c, False), (b, False), (a, True)]
    for t, (state, expected) in enumerate(flown):
        alpha, bank, intervening, _margin = controller.decide(float(t), state, 0.123, -0.456)
        assert intervening is expected, f"step {t}"
        if not intervening:
            assert (alpha, bank) == (0.123, -0.456)
    assert controller.interventions == [(1.0, 4.0), (6.0, None)]


def _sign(vf):
    """+1 where vf's safe set is {V >= 0}, -1 where it is {V <= 0}."""
    return 1.0 if vf.metadata["set"] == "V >= 0" else -1.0


def _split(env, problem, policy, states):
    """States by what binds (testbed.safety._decomposition): {"flare", "fast", "slow"} ->
    lists of (state, alpha, bank); states whose margin is NaN are left out. Checks on the
    way that the fast margin is the fast value's capped by the flare limit."""
    pm, alpha_max, max_sink = problem.point_mass(), problem.domain.max_alpha_rad, problem.touchdown.max_sink_fps
    raw = _sign(env.fast) * env.fast.value(env.grid_state(states, gamma=True)[:, [0, 3, 4]])
    flare = queries.flare_margins(np.ascontiguousarray(states), pm, alpha_max, max_sink)
    out = {"flare": [], "fast": [], "slow": []}
    for s, m_raw, m_flare in zip(states, raw, flare):
        alpha, bank, margin, m_f, m_s = policy.parts(s)
        if math.isnan(margin):
            continue
        assert m_f == pytest.approx(min(m_raw, m_flare), abs=1e-12)
        kind = "flare" if m_flare < m_raw and m_flare <= m_s else "fast" if m_f <= m_s else "slow"
        out[kind].append((s, alpha, bank))
    return out


def test_where_the_flare_limit_binds_the_command_is_the_hardest_pull_up(setup):
    env, problem, policy = setup
    flare = _split(env, problem, policy, _approach_states(problem, np.random.default_rng(10), 1500))["flare"]
    assert len(flare) >= 10
    for _state, alpha, bank in flare:
        assert (alpha, bank) == (problem.domain.max_alpha_rad, 0.0)


def test_where_the_fast_margin_binds_the_command_beats_every_other(setup):
    """Where the fast margin binds and the flare limit does not: the fast problem's exact
    optimum, so no command in the box raises the fast margin faster along the point-mass
    model; the opposite command does worse."""
    env, problem, policy = setup
    d, pm = problem.domain, problem.point_mass()
    rng = np.random.default_rng(5)
    fast = _split(env, problem, policy, _approach_states(problem, rng, 400))["fast"]
    assert len(fast) >= 20
    strictly_better = 0
    for state, alpha, bank in fast[:20]:
        best = _rate(env, env.fast, FAST, state, pm, alpha, bank)
        scale = abs(best) + 1e-12
        for a, mu in zip(rng.uniform(d.min_alpha_rad, d.max_alpha_rad, 30), rng.uniform(-d.max_bank_rad, d.max_bank_rad, 30)):
            assert _rate(env, env.fast, FAST, state, pm, a, mu) <= best + 1e-9 * scale
        opposite_bank = 0.0 if bank != 0.0 else d.max_bank_rad
        opposite = _rate(env, env.fast, FAST, state, pm, d.min_alpha_rad + d.max_alpha_rad - alpha, opposite_bank)
        assert opposite <= best + 1e-9 * scale
        strictly_better += opposite < best - 1e-9 * scale
    assert strictly_better >= 15


def test_level_value_is_the_4d_lookup_on_a_level(setup):
    """queries.level_value (every path reading's and plan arc's lookup, on one stored h
    level) gives the 4-D multilinear lookup's value, its x, y and psi gradient and its
    on-grid flag there, x and y clamped the same way and psi wrapped, at random points
    including off-grid and wrapped ones."""
    env, _problem, _policy = setup
    vf = queries.lookup_args(env.slow)
    g = env.slow.grid
    rng = np.random.default_rng(11)
    point, grad = np.empty(4), np.empty(4)
    span = g.hi - g.lo
    off = 0
    for _ in range(400):
        k = int(rng.integers(0, g.shape[0]))
        x = rng.uniform(g.lo[1] - 0.1 * span[1], g.hi[1] + 0.1 * span[1])
        y = rng.uniform(g.lo[2] - 0.1 * span[2], g.hi[2] + 0.1 * span[2])
        psi = rng.uniform(-3 * math.pi, 3 * math.pi)
        value, dvdx, dvdy, dvdpsi, on = queries.level_value(vf, k, x, y, psi)
        point[:] = g.coordinate_vectors[0][k], x, y, psi
        expected, expected_on = queries.lookup(vf, point, grad)
        assert on == expected_on
        off += not on
        # the level's stored coordinate sits within rounding (~1e-9 of a cell) of the node,
        # so the 4-D lookup mixes in that much of the next level: agreement to 1e-6
        assert value == pytest.approx(expected, rel=1e-6, abs=1e-6)
        assert dvdpsi == pytest.approx(grad[3], rel=1e-6, abs=1e-6)
        if g.lo[1] < x < g.hi[1]:
            assert dvdx == pytest.approx(grad[1], rel=1e-6, abs=1e-6)
        if g.lo[2] < y < g.hi[2]:
            assert dvdy == pytest.approx(grad[2], rel=1e-6, abs=1e-6)
    assert 50 < off < 350  # both on- and off-grid points were checked


def test_where_the_slow_margin_binds_the_command_flies_the_slow_plan(setup):
    """Where the slow margin binds, the command flies queries.slow_plan (over SlowRLV's
    pseudo-controls of the envelope): the bank is the coordinated turn of the plan's turn
    rate, on its side and at most mu_max, wings level where the plan does not turn; alpha
    makes gamma' = GAMMA_GAIN_PER_S (gamma* - gamma), or, clipped to the alpha box, comes
    as close as the box allows."""
    env, problem, policy = setup
    d, pm = problem.domain, problem.point_mass()
    vf, levels, maps, altitudes, bounds = _slow_read(env)
    combos = envelope.pseudo_controls(problem, env.fast, env.slow.grid.coordinate_vectors[0], True)
    params = SlowRLV(env.slow.grid, combos, problem.wind_box(levels), control_mode="min", stretch_ft=tuple(maps)).params
    rng = np.random.default_rng(6)
    states = np.vstack([_approach_states(problem, rng, 200), _states(problem, rng, 100)])
    slow = _split(env, problem, policy, states)["slow"]
    assert len(slow) >= 100
    turning, tracked = 0, 0
    for state, alpha, bank in slow:
        gamma_star, turn, value = queries.slow_plan(state, vf, levels, maps, altitudes, bounds, *params[1:5])
        assert value < 1e300  # every state here has a level below and pseudo-controls to fly
        h, v, gamma, psi = state[0], state[3], state[4], state[5]
        if turn == 0.0:
            assert bank == 0.0
        else:
            g = lift_drag_gravity(pm, h, v, alpha)[2]
            assert math.copysign(1.0, bank) == math.copysign(1.0, turn)
            assert abs(bank) == pytest.approx(min(math.atan(abs(turn) * v / g), d.max_bank_rad), rel=1e-12)
            turning += 1
        gamma_rate = derivatives(pm, h, v, gamma, psi, alpha, bank, 0.0, 0.0)[4]
        wanted = GAMMA_GAIN_PER_S * (gamma_star - gamma)
        if d.min_alpha_rad < alpha < d.max_alpha_rad:
            assert gamma_rate == pytest.approx(wanted, rel=1e-6, abs=1e-9)
            tracked += 1
        elif alpha == d.max_alpha_rad:
            assert gamma_rate <= wanted + 1e-9
        else:
            assert alpha == d.min_alpha_rad and gamma_rate >= wanted - 1e-9
    assert turning >= 20 and tracked >= 20


def test_worst_wind_is_a_corner_that_lowers_the_slow_margin_most(setup):
    """worst_wind is a corner of the bound at the state's h, and no wind in the box lowers
    the slow margin, read as the envelope reads it (queries.slow_value), more over a short
    step. The wind enters only x' and y' (V, gamma, psi are air-relative), so the states a
    step later differ by the wind times the step; the read is piecewise multilinear, and a
    step of 1e-5 s (some 1e-4 ft) keeps its curvature below 1e-10."""
    env, problem, policy = setup
    args, sign, step_s = _slow_read(env), _sign(env.slow), 1e-5
    rng = np.random.default_rng(7)
    checked = lowered = 0
    for state in np.vstack([_states(problem, rng, 30), _approach_states(problem, rng, 30)]):
        if math.isnan(env.margin(state)):
            continue
        wx, wy = policy.worst_wind(state)
        lo_x, hi_x, lo_y, hi_y = problem.wind_box(np.array([state[0]]))[0]
        assert min(abs(wx - lo_x), abs(wx - hi_x)) < 1e-9 and min(abs(wy - lo_y), abs(wy - hi_y)) < 1e-9  # a corner
        moved = np.array([state + step_s * np.array([0.0, w[0], w[1], 0.0, 0.0, 0.0])
                          for w in [(wx, wy), problem.wind.mean(state[0]), (0.0, 0.0),
                                    *((x, y) for x in (lo_x, hi_x) for y in (lo_y, hi_y)),
                                    *zip(rng.uniform(lo_x, hi_x, 10), rng.uniform(lo_y, hi_y, 10))]])
        margins = queries.slow_values(moved, *args, sign)
        if np.isnan(margins).any():  # at the grid's edge, where some of the moves read off it
            continue
        assert (margins[0] <= margins[1:] + 1e-10).all()
        checked += 1
        lowered += margins[0] < margins[3:7].max() - 1e-10
    assert checked >= 40 and lowered >= 20


def test_the_worst_wind_read_after_an_evaluation_is_the_one_read_alone(setup):
    """Policy.worst_wind on a V-free envelope: right after an evaluation at the same state
    it reads that evaluation's slow gradient, else the margins' own; the same corner."""
    env, problem, _policy = setup
    after, alone = Policy(env, problem), Policy(env, problem)
    rng = np.random.default_rng(17)
    for state in np.vstack([_states(problem, rng, 60), _approach_states(problem, rng, 60)]):
        after.evaluate(state, 0.3)
        assert after.worst_wind(state) == alone.worst_wind(state)


def _flipped(vf):
    """The same value function in the other sign convention ({V >= 0} <-> {V <= 0})."""
    flipped = "V >= 0" if vf.metadata["set"] == "V <= 0" else "V <= 0"
    return reach.ValueFunction(vf.grid, -vf.values, dict(vf.metadata, set=flipped))


def _interpolated(vf):
    """The slow value function without its height-march mark: read by 4-D interpolation
    with SlowRLV's optimal control (the paper's path)."""
    return reach.ValueFunction(vf.grid, vf.values, {k: v for k, v in vf.metadata.items() if k != "marched_in"})


def test_either_sign_convention_gives_the_same_decisions(setup):
    # A height-marched slow value is {V <= 0} by construction: queries.slow_value reads the
    # largest (worst) wind corner, queries.slow_plan the smallest stored value, and the flare
    # cap comes with that reading; flipping its sign would change what is read, not the
    # convention. So on the reach-avoid path only the fast value is flipped; both are, on
    # the interpolated (paper's) path, which takes either convention (flare cap left out).
    env, problem, policy = setup
    meta = {k: v for k, v in env.meta.items() if k != "flare"}
    pairs = [(policy, Policy(envelope.Envelope(_flipped(env.fast), env.slow, None, env.meta), problem)),
             (Policy(envelope.Envelope(env.fast, _interpolated(env.slow), None, meta), problem),
              Policy(envelope.Envelope(_flipped(env.fast), _flipped(_interpolated(env.slow)), None, meta), problem))]
    rng = np.random.default_rng(8)
    for state in np.vstack([_states(problem, rng, 60), _approach_states(problem, rng, 60)]):
        for one, other in pairs:
            assert other.evaluate(state) == pytest.approx(one.evaluate(state), rel=1e-12, abs=1e-12, nan_ok=True)
            assert other.worst_wind(state) == one.worst_wind(state)


@pytest.fixture(scope="module")
def sixd(setup):
    """The fixture's envelope with a synthetic 6D value function: smooth, with gradients
    along every axis, on a coarse 6D grid over the fixture's flight domain."""
    env, problem, _policy = setup
    d = problem.domain
    stretch = env.meta["stretch"]
    lo = [np.arcsinh(-100.0 / stretch["h"][0]) * stretch["h"][0], -2000.0, -1000.0, d.min_speed_fps, -0.6, -math.pi]
    hi = [np.arcsinh(1100.0 / stretch["h"][0]) * stretch["h"][0], 800.0, 1000.0, d.max_speed_fps, 0.4, math.pi]
    grid = reach.Grid(lo, hi, (6, 6, 6, 6, 6, 8), periodic=(5,))
    h, x, y, v, g, p = grid.mesh()
    values = grid.broadcast(1e-3 * h + 1e-4 * x ** 2 / 1e3 - 2e-4 * y + 0.5 * ((v - 330.0) / 100.0) ** 2
                            + 2.0 * (g + 0.1) ** 2 - 0.3 * np.cos(p + 0.4) - 0.2)
    vf = reach.ValueFunction(grid, values.astype(np.float32), {"set": "V <= 0"})
    six = envelope.Envelope(env.fast, env.slow, vf, env.meta)
    return six, problem, Policy(six, problem, source="6d")


def test_sixd_margin_command_and_wind(sixd):
    env, problem, policy = sixd
    d, pm = problem.domain, problem.point_mass()
    rng = np.random.default_rng(9)
    lo, hi = [0.0, -1800.0, -900.0, d.min_speed_fps, -0.5, -math.pi], [1000.0, 700.0, 900.0, d.max_speed_fps, 0.3, math.pi]
    for state in rng.uniform(lo, hi, (20, 6)):
        alpha, bank, margin = policy.evaluate(state)
        assert margin == pytest.approx(float(env.margin(state, "6d")), abs=1e-12)
        best = _rate(env, env.sixd, SIXD, state, pm, alpha, bank)
        for a, mu in zip(rng.uniform(d.min_alpha_rad, d.max_alpha_rad, 30), rng.uniform(-d.max_bank_rad, d.max_bank_rad, 30)):
            assert _rate(env, env.sixd, SIXD, state, pm, a, mu) <= best + 1e-9 * abs(best)
        wx, wy = policy.worst_wind(state)
        lo_x, hi_x, lo_y, hi_y = problem.wind_box(np.array([state[0]]))[0]
        worst = _rate(env, env.sixd, SIXD, state, pm, alpha, bank, (wx, wy))
        for w in [problem.wind.mean(state[0]), (lo_x, lo_y), (lo_x, hi_y), (hi_x, lo_y), (hi_x, hi_y)]:
            assert worst <= _rate(env, env.sixd, SIXD, state, pm, alpha, bank, w) + 1e-12
    controller = SafetyController(env, problem, 0.05, 0.02, source="6d")
    state = rng.uniform(lo, hi)
    out = controller.decide(0.0, state, 0.1, 0.2)
    assert out[3] == pytest.approx(float(env.margin(state, "6d")), abs=1e-12)


def test_bad_sources_are_refused(setup):
    env, problem, _policy = setup
    with pytest.raises(ValueError, match="6D"):
        SafetyController(env, problem, 0.05, 0.02, source="6d")
    with pytest.raises(ValueError, match="source"):
        Policy(env, problem, source="3d")


def test_the_lead_commands_the_optimum_ahead_and_takes_over_on_the_margin_ahead(setup):
    """lead_s: the command is the optimum at the state the point mass reaches lead_s ahead
    with the attitude carried by the inner loop (predict: at a first decision, at rest on
    the attitude, it holds it), and the controller takes over where the margin now is
    above its threshold but the margin there is not (while the plain filter passes)."""
    env, problem, policy = setup
    lead, pm, loop = 0.6, problem.point_mass(), np.array(problem.vehicle.attitude_loop)
    rng = np.random.default_rng(11)
    states = _states(problem, rng, 3000)
    attitude = (0.0, math.radians(60.0))  # a hard banked push-over held by the inner loop
    now = env.margin(states)
    ahead = np.array([predict(pm, s, attitude[0], 0.0, attitude[1], 0.0, *attitude, 0.0, 0.0, lead, loop)
                      for s in states])
    later = np.array([policy.evaluate(a)[2] for a in ahead])
    falling = np.flatnonzero(np.isfinite(now) & np.isfinite(later) & (now - later > 0.05))
    assert falling.size >= 3, falling.size
    for k in falling[:3]:
        threshold = 0.5 * (now[k] + later[k])  # between the margin now and the margin ahead
        plain = SafetyController(env, problem, threshold, 0.02)
        assert plain.decide(0.0, states[k], 0.1, 0.2, attitude)[:3] == (0.1, 0.2, False)
        led = SafetyController(env, problem, threshold, 0.02, lead_s=lead)
        alpha, bank, intervening, margin = led.decide(0.0, states[k], 0.1, 0.2, attitude)
        assert intervening and margin == pytest.approx(now[k], abs=1e-12)
        assert (alpha, bank) == policy.evaluate(ahead[k])[:2]
        # without the actual attitude there is nothing to predict with: the plain filter
        assert SafetyController(env, problem, threshold, 0.02, lead_s=lead).decide(
            0.0, states[k], 0.1, 0.2)[:3] == (0.1, 0.2, False)
    with pytest.raises(ValueError, match="lead_s"):
        SafetyController(env, problem, threshold, 0.02, lead_s=-0.1)


def test_the_lead_flies_the_present_command_where_it_predicts_below_the_runway(setup):
    """lead_s near the ground: where the attitude held for lead_s would take the point mass
    below the runway there is no plan at the predicted state, so the command is the
    present state's optimum (the margin and the takeover are unchanged)."""
    env, problem, policy = setup
    lead, pm, loop = 0.6, problem.point_mass(), np.array(problem.vehicle.attitude_loop)
    attitude = (math.radians(5.0), 0.0)
    rng = np.random.default_rng(13)
    checked = 0
    for _ in range(200):
        s = np.array([rng.uniform(2.0, 12.0), rng.uniform(-600.0, 0.0), rng.uniform(-50.0, 50.0),
                      rng.uniform(170.0, 210.0) * 1.6878098571, math.radians(rng.uniform(-6.0, -3.0)),
                      rng.uniform(-0.1, 0.1)])
        ahead = predict(pm, s, attitude[0], 0.0, attitude[1], 0.0, *attitude, 0.0, 0.0, lead, loop)
        if not (ahead[0] < 0.0 and np.isfinite(env.margin(s))):
            continue
        ctl = SafetyController(env, problem, 10.0, 0.02, lead_s=lead)  # above any margin: it flies
        alpha, bank, intervening, margin = ctl.decide(0.0, s, 0.1, 0.2, attitude)
        assert intervening and margin == pytest.approx(env.margin(s), abs=1e-12)
        assert (alpha, bank) == policy.evaluate(s, attitude[1])[:2]
        checked += 1
    assert checked >= 20, checked


def test_the_look_ahead_takes_over_where_the_nominal_command_would_leave(setup):
    """look_ahead_s: with the margins now and at the lead's predicted state above the
    threshold, the controller still takes over when the nominal command held for
    look_ahead_s would take the point mass below it; with the look-ahead off it passes."""
    from testbed.pointmass import rk4_step

    env, problem, policy = setup
    lead, horizon, pm = 0.6, 3.0, problem.point_mass()
    rng = np.random.default_rng(12)
    states = _states(problem, rng, 3000)
    attitude = nominal = (0.0, math.radians(60.0))  # the nominal: a hard banked push-over

    def flown(s, seconds, steps):
        for _ in range(steps):
            s = rk4_step(pm, s, *nominal, 0.0, 0.0, seconds / steps)
        return s

    loop = np.array(problem.vehicle.attitude_loop)
    ahead = [predict(pm, s, attitude[0], 0.0, attitude[1], 0.0, *attitude, 0.0, 0.0, lead, loop) for s in states]
    now, at_lead = env.margin(states), env.margin(np.array(ahead))
    later = env.margin(np.array([flown(a, horizon, 6) for a in ahead]))
    drop = np.minimum(now, at_lead) - later
    cases = np.flatnonzero(np.isfinite(drop) & (drop > 0.05))
    assert cases.size >= 3, cases.size
    for k in cases[:3]:
        threshold = later[k] + 0.5 * drop[k]  # above where the push-over ends, below now and the lead
        off = SafetyController(env, problem, threshold, 0.02, lead_s=lead)
        assert off.decide(0.0, states[k], *nominal, attitude)[2] is False
        on = SafetyController(env, problem, threshold, 0.02, lead_s=lead, look_ahead_s=horizon)
        alpha, bank, intervening, _margin = on.decide(0.0, states[k], *nominal, attitude)
        assert intervening and (alpha, bank) == policy.evaluate(ahead[k])[:2]
    with pytest.raises(ValueError, match="look_ahead_s"):
        SafetyController(env, problem, 0.0, 0.02, lead_s=lead, look_ahead_s=-1.0)


def test_the_prediction_is_the_point_mass_flown_with_the_inner_loop(setup):
    """safety.predict against an independent reference: scipy's adaptive integration of the
    point mass coupled with the inner loop (each angle accelerating at k (command - angle)
    - c rate, clipped), from random states, attitudes, rates, commands and winds."""
    from scipy.integrate import solve_ivp

    from testbed.pointmass import rhs

    _env, problem, _policy = setup
    pm, loop = problem.point_mass(), np.array(problem.vehicle.attitude_loop)
    k_a, c_a, max_a, k_m, c_m, max_m = loop
    rng = np.random.default_rng(21)
    worst = np.zeros(6)
    for _ in range(20):
        s = np.array([rng.uniform(300.0, 1000.0), rng.uniform(-5000.0, 0.0), rng.uniform(-500.0, 500.0),
                      rng.uniform(200.0, 280.0) * 1.6878098571, math.radians(rng.uniform(-15.0, -3.0)),
                      rng.uniform(-0.3, 0.3)])
        a, a_rate, b, b_rate = rng.uniform(0.0, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-0.8, 0.8), rng.uniform(-0.5, 0.5)
        a_cmd, b_cmd = rng.uniform(0.0, 0.35), rng.uniform(-1.0, 1.0)
        wx, wy = rng.uniform(-20.0, 20.0, 2)

        def coupled(_t, z):
            accel_a = min(max(k_a * (a_cmd - z[6]) - c_a * z[7], -max_a), max_a)
            accel_m = min(max(k_m * (b_cmd - z[8]) - c_m * z[9], -max_m), max_m)
            return [*rhs(pm, z[:6], z[6], z[8], wx, wy), z[7], accel_a, z[9], accel_m]

        ref = solve_ivp(coupled, (0.0, 0.6), [*s, a, a_rate, b, b_rate], rtol=1e-10, atol=1e-10,
                        max_step=0.002).y[:6, -1]
        got = predict(pm, s, a, a_rate, b, b_rate, a_cmd, b_cmd, wx, wy, 0.6, loop)
        worst = np.maximum(worst, np.abs(got - ref))
    # measured: 0.12, 0.03, 0.09 ft, 0.15 ft/s, 1.2e-3 and 0.9e-3 rad (the attitude of each
    # 0.05 s step's middle held over it)
    assert np.all(worst <= [0.3, 0.3, 0.3, 0.4, 3e-3, 3e-3]), worst


def test_the_controller_refuses_a_state_without_six_values(setup):
    """decide and worst_wind copy the state into their buffer in one slice assignment,
    which would spread one value over all six: a state of another length is an error."""
    env, problem, _policy = setup
    controller = SafetyController(env, problem, 0.05, 0.02)
    for bad in (np.zeros(5), np.zeros((1, 6)), [1000.0]):
        with pytest.raises(ValueError, match="six values"):
            controller.decide(0.0, bad, 0.1, 0.0)
        with pytest.raises(ValueError, match="six values"):
            controller.worst_wind(bad)
    with pytest.raises(TypeError):
        controller.decide(0.0, 1000.0, 0.1, 0.0)


def test_the_prediction_on_scalars_is_its_scheme_written_out():
    """safety.predict runs its midpoint steps on scalars (pointmass.midpoint_scalars, the
    held controls located once a step); its scheme written out in Python with the point
    mass's rhs (each step at the attitude of its middle, from two semi-implicit Euler half
    steps of the inner loop) must give the same state to the bit."""
    from testbed.pointmass import make_params, rhs
    from testbed.safety import PREDICTION_STEP_S
    from testbed.vehicle import load_vehicle

    vehicle = load_vehicle()
    pm, loop = make_params(vehicle, runway_elevation_ft=15.0), np.array(vehicle.attitude_loop)
    k_a, c_a, max_a, k_m, c_m, max_m = loop
    rng = np.random.default_rng(41)
    for lead in (0.6, 0.33, 1.0):
        for _ in range(30):
            s = np.array([rng.uniform(0.0, 4000.0), rng.uniform(-16000.0, 4000.0), rng.uniform(-6000.0, 6000.0),
                          rng.uniform(250.0, 420.0), rng.uniform(-0.4, 0.05), rng.uniform(-math.pi, math.pi)])
            a, a_rate, b, b_rate = rng.uniform(-0.05, 0.4), rng.uniform(-0.5, 0.5), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)
            a_cmd, b_cmd, wx, wy = rng.uniform(-0.05, 0.4), rng.uniform(-1.0, 1.0), *rng.uniform(-30.0, 30.0, 2)
            got = predict(pm, s, a, a_rate, b, b_rate, a_cmd, b_cmd, wx, wy, lead, loop)
            n = max(1, math.ceil(lead / PREDICTION_STEP_S - 1e-9))
            dt, state = lead / n, s
            for _step in range(n):
                for half in range(2):
                    accel = min(max(k_a * (a_cmd - a) - c_a * a_rate, -max_a), max_a)
                    a_rate += accel * 0.5 * dt
                    a += a_rate * 0.5 * dt
                    accel = min(max(k_m * (b_cmd - b) - c_m * b_rate, -max_m), max_m)
                    b_rate += accel * 0.5 * dt
                    b += b_rate * 0.5 * dt
                    if half == 0:
                        a_mid, b_mid = a, b
                k1 = rhs(pm, state, a_mid, b_mid, wx, wy)
                k2 = rhs(pm, state + 0.5 * dt * k1, a_mid, b_mid, wx, wy)
                state = state + dt * k2
            np.testing.assert_array_equal(got, state)


def test_the_prediction_follows_jsbsim_where_the_attitude_held_does_not():
    """The lead's prediction against JSBSim itself: 0.3 s into a step of the commands, the
    state 0.6 s later from the actual attitude and the inner loop's rates (Sample.alpha_rate,
    bank_rate) carried toward the commands, against the attitude held. The flight-path
    angle and heading, which the envelope's margins turn on, come out several times closer
    (measured: 0.6 to 1.1e-3 rad against 4 to 12e-3 in gamma, 0.3 to 0.5e-3 against 6.5 to
    19e-3 in psi). The height is not compared: JSBSim's is the main gear's, which the pitch
    change moves by about a foot."""
    from testbed.geodesy import Runway
    from testbed.pointmass import make_params, rk4_step
    from testbed.sim import RLVSim
    from testbed.vehicle import load_vehicle

    vehicle = load_vehicle()
    pm, loop = make_params(vehicle, runway_elevation_ft=Runway().elevation_ft), np.array(vehicle.attitude_loop)
    new_err, held_err = [], []
    for a0, a1, mu0, mu1 in [(5.0, 12.0, 0.0, 30.0), (12.0, 3.0, 30.0, -30.0), (8.0, 8.0, 0.0, 60.0),
                             (10.0, 16.0, -20.0, 0.0)]:
        sim = RLVSim([3000.0, -8000.0, 0.0, 220.0 * 1.6878098571, math.radians(-8.0), 0.0],
                     alpha0=math.radians(a0), bank0=math.radians(mu0))
        sim.command(math.radians(a1), math.radians(mu1))
        s0 = sim.step(round(0.3 / sim.dt))
        truth = sim.step(round(0.6 / sim.dt)).state
        got = predict(pm, s0.state, s0.alpha, s0.alpha_rate, s0.bank, s0.bank_rate, math.radians(a1),
                      math.radians(mu1), 0.0, 0.0, 0.6, loop)
        held = rk4_step(pm, s0.state, s0.alpha, s0.bank, 0.0, 0.0, 0.6)
        assert abs(s0.bank_rate) > 0.1  # the loop is moving
        new_err.append(np.abs(got - truth)[3:])
        held_err.append(np.abs(held - truth)[3:])
    new_err, held_err = np.array(new_err), np.array(held_err)
    assert np.all(new_err[:, 1:] <= [2e-3, 1e-3]), new_err  # gamma, psi (rad)
    assert np.all(new_err[:, 1:] < 0.3 * held_err[:, 1:]), (new_err, held_err)
    assert np.all(new_err[:, 0] <= 0.1) and new_err[:, 0].sum() < 0.2 * held_err[:, 0].sum(), (new_err, held_err)


def test_the_decision_does_not_feed_back_the_command_sent_before(setup):
    """The lead's prediction carries the attitude's own motion, not the previous command:
    fed back, the command made the prediction, and so the next command, swing (alpha
    reversing by more than 5 deg 13 times as often in careless-pilot.toml flights). The
    same state, attitude and rates give the same decision whatever was sent before."""
    env, problem, _policy = setup
    rng = np.random.default_rng(31)
    states = _states(problem, rng, 40)
    attitude = (0.1, 0.3, 0.2, -0.4)  # alpha, bank (rad) and their rates (rad/s)
    for s in states:
        fresh = SafetyController(env, problem, 10.0, 0.02, lead_s=0.6)  # above any margin: it flies
        after = SafetyController(env, problem, 10.0, 0.02, lead_s=0.6)
        after.decide(0.0, s, 0.35, -1.0, attitude)  # an earlier decision, another nominal
        got, again = fresh.decide(0.1, s, 0.0, 1.0, attitude), after.decide(0.1, s, 0.0, 1.0, attitude)
        assert got[:2] == again[:2] or (np.isnan(got[0]) and np.isnan(again[0])), (got, again)


@pytest.mark.parametrize("path", ["reach-avoid", "interpolated"])
def test_the_controllers_decisions_are_those_of_its_margins(setup, path):
    """SafetyController.decide with the lead and the look-ahead on a V-free decomposition
    (one compiled call, safety._decide_decomposition) against the rule written out on
    Envelope.margin and Policy.evaluate: take over unless the present margin, the margin at
    the predicted state and the margin where the nominal command held for look_ahead_s
    takes it are all above the threshold (margin, margin + hysteresis while intervening),
    and fly the predicted state's command (the present's once the prediction is below the
    runway), with the same interventions. On the reach-avoid envelope (flare cap, slow
    value read along the flight path) and on its interpolated twin (the paper's path),
    over states deep inside (a gentle command), anywhere in the domain and near the
    runway (random commands), so that it takes over, hands back and predicts below the
    runway."""
    env, problem, _policy = setup
    if path == "interpolated":
        env = envelope.Envelope(env.fast, _interpolated(env.slow), None,
                                {k: v for k, v in env.meta.items() if k != "flare"})
    policy = Policy(env, problem)
    rng = np.random.default_rng(41)
    pool = _states(problem, rng, 4000)
    margins = env.margin(pool)
    # this coarse grid has no inside (every margin is negative): the threshold sits among
    # the margins instead, above 80 % of them, and "inside" is above 97 %
    controller = SafetyController(env, problem, float(np.nanquantile(margins, 0.8)), 1.0, lead_s=0.6,
                                  look_ahead_s=3.0)
    assert controller._fused
    inside = pool[margins > np.nanquantile(margins, 0.97)]
    assert len(inside) >= 20, len(inside)
    flips, cleared, below = decide_against_the_rule(controller, env, policy, problem, rng, inside,
                                                    (pool, _approach_states(problem, rng, 600)),
                                                    (0.1, 0.0), 600)
    assert flips >= 20 and 20 <= cleared <= 580 and below >= 5, (flips, cleared, below)
    # every decision after the first called the compiled kernel straight (safety._direct)
    from testbed.safety import _decide_decomposition
    decision = controller.policy._entries[_decide_decomposition]
    assert not isinstance(decision, nb.core.dispatcher.Dispatcher), decision


class _Held:
    """A policy that holds one command (margin 0, calm air): for fly_point_mass's ends."""

    def __init__(self, alpha_rad, bank_rad):
        self.command = (alpha_rad, bank_rad)

    def evaluate(self, _state):
        return (*self.command, 0.0)

    def worst_wind(self, _state):
        return 0.0, 0.0


def test_the_point_mass_check_ends_where_a_flight_in_jsbsim_would(setup):
    """fly_point_mass ends as testbed.flyrun's flights do: above the domain's ceiling, a
    stall below its speed, beyond its x limit, the time limit, each with its reason and no touchdown; a
    touchdown with none."""
    from testbed.safety import fly_point_mass

    _env, problem, _policy = setup
    d = problem.domain
    start = np.array([800.0, -3000.0, 0.0, 230.0 * 1.6878098571, math.radians(-6.0), 0.0])
    td, worst, end = fly_point_mass(_Held(d.max_alpha_rad, 0.0), problem, start, worst_wind=False)
    assert td is None and worst == 0.0 and end == f"left the flight domain: h = 1001 ft above {d.max_altitude_ft:.0f} ft"
    slow = np.array([300.0, -3000.0, 0.0, 160.0 * 1.6878098571, math.radians(10.0), 0.0])  # climbing, slowing
    td, _worst, end = fly_point_mass(_Held(math.radians(10.0), 0.0), problem, slow, worst_wind=False)
    assert td is None and end.startswith("stall: V = ") and end.endswith("below 150 kt"), end
    away = np.array([800.0, d.min_x_ft + 300.0, 0.0, 230.0 * 1.6878098571, math.radians(-3.0), math.pi])
    td, _worst, end = fly_point_mass(_Held(math.radians(6.0), 0.0), problem, away, worst_wind=False)
    assert td is None and end.startswith("left the flight domain: x = ") and f"below {d.min_x_ft:.0f} ft" in end, end
    td, _worst, end = fly_point_mass(_Held(math.radians(6.0), 0.0), problem, start, worst_wind=False, t_max_s=0.2)
    assert td is None and end == "time limit: 0.2 s"
    low = np.array([300.0, -4000.0, 0.0, 230.0 * 1.6878098571, math.radians(-6.0), 0.0])
    td, _worst, end = fly_point_mass(_Held(math.radians(4.0), 0.0), problem, low, worst_wind=False)
    assert end == "" and td[0] == pytest.approx(0.0, abs=1e-9) and low[1] < td[1] < d.max_x_ft, (end, td)
    broken = low.copy()
    broken[3] = math.nan
    assert fly_point_mass(_Held(math.radians(4.0), 0.0), problem, broken, worst_wind=False) == (None, math.inf,
                                                                                                 "non-finite state")
    assert d.why_outside(broken) == "left the flight domain: a non-finite state"


def test_direct_is_the_compiled_function_of_exactly_those_types_or_the_dispatcher():
    """safety._direct: the overload the dispatcher ran for the arguments' own types, which
    computes what the dispatcher does; where the dispatcher converted the arguments to
    another overload's types, the dispatcher itself."""
    from testbed.safety import _direct

    @nb.njit
    def scaled(x, factors):
        return x * factors[0] + factors[1]

    factors = (np.array([2.0]), 0.5)
    assert scaled(1.5, factors) == 3.5
    straight = _direct(scaled, (1.5, factors))
    assert not isinstance(straight, nb.core.dispatcher.Dispatcher)
    assert straight(-4.0, factors) == scaled(-4.0, factors) == -7.5
    typed = nb.njit("float64(float64)")(lambda x: 2.0 * x)
    assert typed(3) == 6.0  # an int converted to the float64 overload
    assert _direct(typed, (3,)) is typed


def test_the_midpoint_prediction_is_as_accurate_as_the_rk4_one(monkeypatch):
    """benchmarks/prediction_accuracy.py's check on 300 states: 0.6 s ahead, the midpoint
    steps (stop 34) and the RK4 steps before them lie as far from a 0.0005 s reference,
    under 0.1 deg of gamma and psi and 0.3 ft/s of airspeed: the held attitude of each step,
    not the point mass's integrator, is the error."""
    from pathlib import Path

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from prediction_accuracy import draws, errors

    from testbed.pointmass import make_params
    from testbed.vehicle import load_vehicle

    vehicle = load_vehicle()
    e = errors(make_params(vehicle), np.array(vehicle.attitude_loop, dtype=float), *draws(300, seed=5))
    mid, rk4 = e["midpoint"].max(axis=0), e["rk4_baseline"].max(axis=0)
    assert np.all(mid <= 1.02 * rk4 + 1e-9), (mid, rk4)
    assert e["between"][:, 4].max() < 1e-5  # rad: the two predictions, far closer than either to the reference
    assert math.degrees(mid[4]) < 0.1 and math.degrees(mid[5]) < 0.1 and mid[3] < 0.3, mid
