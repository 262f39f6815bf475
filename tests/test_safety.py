"""The safety controller (testbed.safety) over a coarse reach-avoid envelope of a small,
low-ceiling scenario: its margin against the envelope's, take-over and hand-back with
hysteresis, the optimal command and the worst wind against the point-mass dynamics, both
sign conventions, and the 6D path on a synthetic 6D value function."""

import math

import numpy as np
import pytest

import reach
from testbed import envelope, scenario
from testbed.pointmass import derivatives
from testbed.safety import Policy, SafetyController, optimal_command
from testbed.stretch import jacobian

SCENARIO = """
name = "safety-test"
[flight_domain]
max_altitude_ft = 1000.0
min_x_ft = -5000.0
max_x_ft = 1000.0
max_abs_y_ft = 1200.0
[envelope]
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


def _physical_gradient(env, vf, state, names):
    """Gradient of vf's interpolant (with its margin sign) in physical units at a state,
    axes `names` of (h, x, y, V, gamma, psi)."""
    index = [("h", "x", "y", "V", "gamma", "psi").index(n) for n in names]
    point = env.grid_state(state, gamma="gamma" in names and vf is env.fast)[index]
    grad = vf.gradient(point)
    stretch = env.meta["stretch"]
    for k, name in enumerate(names):
        if name in stretch and (name != "gamma" or vf is env.fast):
            grad[k] /= jacobian(point[k], stretch[name][0])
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
    np.testing.assert_array_equal(np.isnan(margins), np.isnan(env.margin(states)))
    assert np.isnan(margins[:20]).all() and not np.isnan(margins[20:]).any()
    np.testing.assert_allclose(margins[20:], env.margin(states[20:]), rtol=0, atol=1e-12)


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


def _binding(policy, states):
    """Split states by which margin binds: (fast-binding, slow-binding) lists of
    (state, alpha, bank)."""
    fast, slow = [], []
    for s in states:
        alpha, bank, _m, m_f, m_s = policy.parts(s)
        (fast if m_f <= m_s else slow).append((s, alpha, bank))
    return fast, slow


def test_where_the_fast_margin_binds_the_command_beats_every_other(setup):
    """The fast problem's exact optimum: no command in the box raises the binding (fast)
    margin faster along the point-mass model; the opposite command does worse."""
    env, problem, policy = setup
    d, pm = problem.domain, problem.point_mass()
    rng = np.random.default_rng(5)
    fast, _slow = _binding(policy, _states(problem, rng, 3000))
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


def test_where_the_slow_margin_binds_the_turn_is_on_its_side_and_keeps_the_flare(setup):
    env, problem, policy = setup
    d, pm = problem.domain, problem.point_mass()
    _fast, slow = _binding(policy, _states(problem, np.random.default_rng(6), 400))
    assert len(slow) >= 20
    turned = 0
    for state, alpha, bank in slow:
        ours = _rate(env, env.slow, SLOW, state, pm, alpha, bank)
        mirrored = _rate(env, env.slow, SLOW, state, pm, alpha, -bank)
        assert ours >= mirrored - 1e-12 * (abs(ours) + 1e-12)
        turned += ours > mirrored
        if 0.0 < abs(bank) < d.max_bank_rad:  # the fast problem wanted the wings level: lift still holds the path
            assert derivatives(pm, state[0], state[3], state[4], state[5], alpha, bank, 0.0, 0.0)[4] >= -1e-12
    assert turned >= 5


def test_worst_wind_is_in_the_bound_and_worst(setup):
    env, problem, policy = setup
    pm = problem.point_mass()
    rng = np.random.default_rng(7)
    for state in _states(problem, rng, 30):
        wx, wy = policy.worst_wind(state)
        lo_x, hi_x, lo_y, hi_y = problem.wind_box(np.array([state[0]]))[0]
        assert min(abs(wx - lo_x), abs(wx - hi_x)) < 1e-9 and min(abs(wy - lo_y), abs(wy - hi_y)) < 1e-9  # a corner
        worst = _rate(env, env.slow, SLOW, state, pm, 0.1, 0.0, (wx, wy))
        mean = problem.wind.mean(state[0])
        others = [mean, *((x, y) for x in (lo_x, hi_x) for y in (lo_y, hi_y)),
                  *zip(rng.uniform(lo_x, hi_x, 10), rng.uniform(lo_y, hi_y, 10))]
        if lo_x <= 0.0 <= hi_x and lo_y <= 0.0 <= hi_y:
            others.append((0.0, 0.0))
        for w in others:
            assert worst <= _rate(env, env.slow, SLOW, state, pm, 0.1, 0.0, w) + 1e-12


def _flipped(vf):
    """The same value function in the other sign convention ({V >= 0} <-> {V <= 0})."""
    flipped = "V >= 0" if vf.metadata["set"] == "V <= 0" else "V <= 0"
    return reach.ValueFunction(vf.grid, -vf.values, dict(vf.metadata, set=flipped))


def test_either_sign_convention_gives_the_same_decisions(setup):
    env, problem, policy = setup
    other = Policy(envelope.Envelope(_flipped(env.fast), _flipped(env.slow), None, env.meta), problem)
    for state in _states(problem, np.random.default_rng(8), 100):
        assert other.evaluate(state) == pytest.approx(policy.evaluate(state), rel=1e-12, abs=1e-12)
        assert other.worst_wind(state) == policy.worst_wind(state)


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
