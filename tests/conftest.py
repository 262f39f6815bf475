"""Shared fixtures: one coarse reach-avoid envelope per test session, over a low
final-approach domain, so that every test that needs an envelope pays for it once."""

import math

import numpy as np
import pytest

from testbed import envelope, scenario
from testbed.units import FPS_PER_KT

COARSE_SCENARIO = """\
name = "coarse"
[flight_domain]
max_altitude_ft = 2500.0
min_x_ft = -12000.0
max_x_ft = 3000.0
max_abs_y_ft = 5000.0
[envelope]
slow_speed_axis = false
fast_grid = [19, 19, 19]
slow_grid = [13, 33, 25, 48]
position_stretch_ft = 200.0
[initial]
min_altitude_ft = 800.0
max_altitude_ft = 1800.0
min_x_ft = -10000.0
max_x_ft = -4000.0
min_y_ft = -300.0
max_y_ft = 300.0
min_speed_kt = 190.0
max_speed_kt = 230.0
min_gamma_deg = -12.0
max_gamma_deg = -6.0
min_heading_deg = -5.0
max_heading_deg = 5.0
[campaign]
runs = 4
"""


# The test files that take longest (their fixtures included; `--durations` in pyproject's
# addopts prints the figures), run first: pytest-xdist hands out whole files in collection
# order (--dist loadfile --no-loadscope-reorder), two to each worker to begin with, and a
# long file started last would hold one core while the other idles. test_energy_slow.py is
# third, so the worker of test_quickstart.py runs it next and loads the energy march's
# kernels that test_quickstart.py compiled (numba's cache on disk), while the other worker
# runs test_campaign.py. (test_energy_slow.py on the other worker instead measured 460 s
# against 400 s, on a machine whose speed varies by more than that difference between runs.)
# The rest keep their order.
SLOWEST_FIRST = ("test_quickstart.py", "test_campaign.py", "test_energy_slow.py", "test_reach_ndim.py",
                 "test_reach_analytic.py", "test_reach_air3d.py", "test_fuzz_inputs.py", "test_rlv_systems.py",
                 "test_safety.py", "test_envelope.py", "test_reach_solver.py")


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


@pytest.fixture(scope="session")
def coarse(tmp_path_factory):
    """(scenario path, Scenario, Problem, Envelope, envelope file) of the coarse scenario."""
    folder = tmp_path_factory.mktemp("coarse")
    path = folder / "coarse.toml"
    path.write_text(COARSE_SCENARIO)
    scn = scenario.load(path)
    problem = envelope.Problem.from_scenario(scn)
    env, env_path, _loaded = envelope.compute_or_load(problem, folder / "cache", progress=lambda _m: None)
    return path, scn, problem, env, env_path


def state6(h, x, y, v_kt, gamma_deg, psi_deg):
    """A state (h, x, y, V, gamma, psi) in ft, ft/s and rad from ft, kt and deg."""
    return np.array([h, x, y, v_kt * FPS_PER_KT, math.radians(gamma_deg), math.radians(psi_deg)])


# States no envelope may call inside (issue 4's physics checks), with why: each envelope's
# tests assert it of its own envelope
CANNOT_LAND = [
    (state6(1000.0, -6000.0, 0.0, 140.0, -8.0, 0.0), "below 150 kt"),
    (state6(300.0, -8000.0, 0.0, 200.0, -5.0, 180.0), "low, far out and heading away"),
    (state6(500.0, -11500.0, 0.0, 200.0, -5.0, 0.0), "too low to glide 11,500 ft (L/D about 6)"),
    (state6(40.0, -1200.0, 0.0, 190.0, -25.0, 0.0), "40 ft up diving at 25 deg: no room to flare"),
]


def assert_every_inside_run_landed(rows, margin):
    """The check the project exists for: every run started inside the envelope with at
    least `margin` and touched down within every constraint (the failures listed)."""
    assert all(r["grp"] == "inside" and r["margin0"] >= margin for r in rows)
    assert [r["outcome"] for r in rows] == ["landed"] * len(rows), [(r["outcome"], r["reason"]) for r in rows]


def decide_against_the_rule(controller, env, policy, problem, rng, inside, elsewhere, glide, decisions):
    """SafetyController.decide (lead 0.6 s, look-ahead 3 s) against its rule written out
    on whole evaluations (Envelope.margin, Policy.evaluate): take over unless the present
    margin, the margin at the predicted state and the margin where the nominal command
    held for 3 s (six RK4 steps) takes it are all above the threshold (controller.margin,
    plus its hysteresis while intervening), and fly the predicted state's command (the
    present's once the prediction is below the runway), with the same interventions.
    Half the states are drawn from `inside` with the glide command (alpha, bank) as
    attitude and nominal, the rest from `elsewhere`, two arrays of states (30 % and 20 % of
    the draws), with random ones; the attitude's rates are random, the wind (5, -3) ft/s, and
    half of the decisions follow a worst_wind at the same state (the worst-case wind
    mode). Returns (flips, cleared, predictions below the runway) for the caller's
    coverage checks."""
    from testbed.pointmass import rk4_step
    from testbed.safety import predict
    pm, loop = problem.point_mass(), np.array(problem.vehicle.attitude_loop)
    first, second = elsewhere
    intervening, flips, cleared, below, interventions = False, 0, 0, 0, []
    for k in range(decisions):
        pick = rng.uniform()
        if pick < 0.5:
            s, attitude = inside[rng.integers(len(inside))], glide
            nominal = attitude
        else:
            s = first[rng.integers(len(first))] if pick < 0.8 else second[rng.integers(len(second))]
            attitude = (float(rng.uniform(0.0, 0.3)), float(rng.uniform(-0.8, 0.8)))
            nominal = (float(rng.uniform(0.0, 0.35)), float(rng.uniform(-1.0, 1.0)))
        wind = (5.0, -3.0)
        threshold = controller.margin + (controller.hysteresis if intervening else 0.0)
        rates = tuple(rng.uniform(-0.3, 0.3, 2))
        ahead = predict(pm, s, attitude[0], rates[0], attitude[1], rates[1], *attitude, wind[0], wind[1], 0.6, loop)
        look = ahead
        for _ in range(6):
            look = rk4_step(pm, look, nominal[0], nominal[1], wind[0], wind[1], 0.5)
        margin = env.margin(s)
        alpha, bank, margin_ahead = policy.evaluate(ahead, attitude[1])
        if not ahead[0] > 0.0:
            alpha, bank, _m = policy.evaluate(s, attitude[1])
        clear = margin > threshold and margin_ahead > threshold and env.margin(look) > threshold
        if intervening and clear:
            interventions[-1] = (interventions[-1][0], 0.1 * k)
        elif not intervening and not clear:
            interventions.append((0.1 * k, None))
        flips += intervening == clear
        cleared += clear
        below += not ahead[0] > 0.0
        intervening = not clear
        expected = (alpha, bank, True, margin) if intervening else (*nominal, False, margin)
        if rng.uniform() < 0.5:
            controller.worst_wind(s)
        got = controller.decide(0.1 * k, s, *nominal, (*attitude, *rates), wind)
        assert np.array_equal(np.array(got, dtype=float), np.array(expected, dtype=float), equal_nan=True), (
            k, s, got, expected)
    assert controller.interventions == interventions
    return flips, cleared, below
