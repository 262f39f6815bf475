"""The energy-aware slow problem (testbed.energy_slow, envelope key slow_speed_axis) on a
small grid: its touchdown target holds the speed band, it is neither empty nor
everything, the value realises itself in its own model (benchmarks/
energy_model_check.py's flight), its pictures read it at the best airspeed
(testbed.slow_slices), and JSBSim flies it with the safety controller."""

import dataclasses
import math
import sys
from pathlib import Path

import numba as nb
import numpy as np
import pytest

import reach
from testbed import energy_read, envelope, scenario, slow_slices
from testbed.flyrun import envelope_slice, fly_run
from testbed.units import FPS_PER_KT

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from energy_model_check import fly_model  # noqa: E402

from conftest import CANNOT_LAND, COARSE_SCENARIO, assert_every_inside_run_landed, decide_against_the_rule, state6  # noqa: E402

# the coarse test grid (about 25 s single-threaded): smaller slow grids leave it empty, and
# so does the default wings_level_below_ft of 40 ft on this grid (scenarios/coarse-test-energy.toml);
# the default long_margin_ft of 25 ft leaves no start of the test box inside by 0.01 (its x
# nodes near the box are at 0, +-61 and +-127 ft: aimed at 75 ft, the 61 ft node keeps 0.14
# of the box's margin instead of 0.39), and the default heading_margin_deg of 2.5 deg puts
# its 7.5 deg psi nodes on the aimed limit, so the whole box and heading limit are aimed for here
SMALL = COARSE_SCENARIO.replace("slow_speed_axis = false\n", "slow_speed_axis = true\ngamma_state_below_ft = 120.0\n"
                                "wings_level_below_ft = 20.0\nlong_margin_ft = 0.0\nheading_margin_deg = 0.0\n")


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    folder = tmp_path_factory.mktemp("energy")
    path = folder / "small.toml"
    path.write_text(SMALL)
    problem = envelope.Problem.from_scenario(scenario.load(path))
    env, _file, _loaded = envelope.compute_or_load(problem, folder / "cache", progress=lambda _m: None)
    return problem, env, path, _file


def _state(h, x, v_kt, gamma_deg):
    return np.array([h, x, 0.0, v_kt * FPS_PER_KT, math.radians(gamma_deg), 0.0])


def test_the_envelopes_own_command_lands_the_point_mass_from_inside_against_its_worst_wind(small):
    """Consistency (issue 4's check), on the model the envelope was computed for: from 12
    starts of the scenario's initial box inside with margin > 0.02, the point mass flown
    with the envelope's own command (Policy) against its worst-case wind lands within every
    limit (measured: 40 of 40 of this draw, benchmarks/consistency.py on
    scenarios/coarse-test-energy.toml, this envelope; the V-free decomposition's
    counterpart is a known gap, tests/test_envelope.py). The margin along the way is not
    asserted: on this coarse grid it dips below 0 in 3 of the 12 flights, to -0.020 at
    worst (measured at stop 29), the value being interpolated between its nodes."""
    from consistency import outcome
    from testbed import initial
    from testbed.safety import Policy, fly_point_mass
    problem, env, path, _file = small
    (lo, hi), rng, starts = initial.box(scenario.load(path)), np.random.default_rng(7), []
    while len(starts) < 12:
        start = rng.uniform(lo, hi)
        if env.margin(start) > 0.02:
            starts.append(start)
    policy = Policy(env, problem)
    results = []
    for start in starts:
        td, worst, end = fly_point_mass(policy, problem, start, worst_wind=True)
        results.append((end or outcome(problem.touchdown, td), worst))
    assert [r for r, _worst in results] == ["landed"] * len(starts), results


def test_a_state_seconds_from_a_gentle_touchdown_is_inside_the_default_envelope(small):
    """Physics sanity (issue 4's checks) on the energy-aware envelope, the default: 40 ft
    up, sinking 11 ft/s at 190 kt, 1,100 ft short (touchdown in 3.6 s near the threshold)."""
    assert small[1].inside(state6(40.0, -1100.0, 0.0, 190.0, -2.0, 0.0))


@pytest.mark.parametrize("state, why", CANNOT_LAND)  # below 150 kt: off the V axis, the margin NaN
def test_states_that_cannot_land_are_outside_the_default_envelope(small, state, why):
    env = small[1]
    assert not env.inside(state) and not env.margin(state) > 0.0, why


def test_a_larger_wind_bound_shrinks_the_default_envelope(small):
    """The energy-aware slow value with the wind bound at 4 sigma instead of 2: fewer
    inside nodes, and (almost) none that the 2 sigma bound leaves outside."""
    problem, env, _path, _file = small
    windy = envelope.compute(dataclasses.replace(problem, wind_bound_sigmas=4.0), progress=lambda _m: None)
    basin, windy_basin = env.slow.values <= 0.0, windy.slow.values <= 0.0
    assert 0 < windy_basin.sum() < basin.sum()  # measured: 512 of 6,972 inside nodes left
    assert np.mean(windy_basin & ~basin) < 1e-3


def test_the_runway_level_holds_the_touchdown_speed_band(small):
    problem, env, _path, _file = small
    levels = np.array(env.slow.metadata["levels_ft"])
    ground = env.slow.values[int(np.flatnonzero(np.isclose(levels, 0.0))[0])]
    v_nodes = env.slow.grid.coordinate_vectors[4]
    inside_speeds = v_nodes[(ground <= 0.0).any(axis=(0, 1, 2))]
    t = problem.touchdown
    assert inside_speeds.size and inside_speeds.min() >= t.min_speed_fps - 1e-6
    assert inside_speeds.max() <= t.max_speed_fps + 1e-6


def test_the_envelope_is_neither_empty_nor_everything(small):
    _problem, env, _path, _file = small
    share = float(np.mean(env.slow.values[3:] <= 0.0))
    assert 1e-4 < share < 0.5, share


def _random_states(problem, n, seed):
    """States over the whole domain, a third below 150 ft (the terminal march) and some
    near the box, off the V axis among them."""
    d = problem.domain
    rng = np.random.default_rng(seed)
    states = rng.uniform([0.0, d.min_x_ft, -d.max_abs_y_ft, d.min_speed_fps - 20.0, -0.5, -math.pi],
                         [d.max_altitude_ft, d.max_x_ft, d.max_abs_y_ft, d.max_speed_fps, 0.1, math.pi], (n, 6))
    states[: n // 3, 0] = rng.uniform(0.0, 150.0, n // 3)
    states[n // 3: n // 2, 1:3] = rng.uniform(-300.0, 300.0, (n // 2 - n // 3, 2))
    return states


def test_the_margin_of_one_state_is_the_margin_of_the_array(small):
    """The one-state margin (energy_read.margin_one, one compiled call for the controller)
    against the array path, NaN off the grids included, above and below the terminal top."""
    problem, env, _path, _file = small
    states = _random_states(problem, 3000, 4)
    one = np.array([env.margin(s) for s in states])
    assert np.isnan(one).any() and (one > 0.0).any() and (one < 0.0).any()  # every case covered
    np.testing.assert_allclose(one, env.margin(states), rtol=0, atol=1e-12, equal_nan=True)


def _same(a, b):
    """Tuples of numbers equal element by element, NaN equal to NaN."""
    return np.array_equal(np.array(a, dtype=float), np.array(b, dtype=float), equal_nan=True)


def test_the_margin_above_a_threshold_is_decided_as_the_margin_itself(small):
    """Envelope.margin_exceeds and Policy.margin_exceeds (readings that stop at the first
    pseudo-control proving the margin above a threshold: the controller's tests of its
    predicted and look-ahead states) answer margin > threshold exactly, at fixed
    thresholds and at each state's own margin and the float just below it; a stopped
    reading leaves no plan behind for the evaluation at the same state that follows, nor
    for worst_wind at the state evaluated before it."""
    from testbed.safety import Policy
    problem, env, _path, _file = small
    states = _random_states(problem, 900, 6)
    policy, reference = Policy(env, problem), Policy(env, problem)
    wind0 = reference.worst_wind(states[0])
    policy.worst_wind(states[0])
    rng = np.random.default_rng(7)
    stopped = 0  # the Policy's readings that stopped (a plan of NaN; none of these states' gamma is NaN)
    for s in states:
        bank = float(rng.uniform(-1.0, 1.0))
        margin = env.margin(s)
        full = reference.evaluate(s, bank)
        reference.worst_wind(s)
        assert _same([full[2], reference.evaluated_margin(s)], [margin, margin])  # the controller's present margin
        thresholds = [-0.3, 0.0, 0.05]
        if math.isfinite(margin):
            thresholds += [margin, np.nextafter(margin, -math.inf)]
        for threshold in thresholds:
            assert env.margin_exceeds(s, threshold) == (margin > threshold), (s, threshold, margin)
            assert policy.margin_exceeds(s, threshold, bank) == (full[2] > threshold), (s, threshold, full)
            stopped += bool(np.isnan(policy._plan[:4]).all())
            assert _same(policy.worst_wind(states[0]), wind0), (s, threshold)  # also: the next test reads afresh
            assert policy.margin_exceeds(s, threshold, bank) == (full[2] > threshold), (s, threshold, full)
            assert _same(policy.evaluate(s, bank), full), (s, threshold)
            policy.worst_wind(states[0])
    assert stopped >= 300, stopped  # the readings did stop (else this tests nothing)
    margins = env.margin(states)
    np.testing.assert_array_equal(env.margin_exceeds(states, 0.0), margins > 0.0)  # many states at once


def test_the_warm_start_changes_neither_the_value_nor_the_plan(small):
    """energy_read.read's warm start (out's fifth slot: the pseudo-control tried first, left
    at the best one): from any first pseudo-control the value and the plan are those of the
    reading in the fixed order, with and without the vehicle's bank, above and below the
    terminal top, and a reading that stops answers "below the bound?" the same."""
    problem, env, _path, _file = small
    args = envelope.energy_read_args(env)
    n_c = args[6].shape[0]
    rng = np.random.default_rng(13)
    fixed, warm, stopped = np.zeros(4), np.zeros(5), 0
    for s in _random_states(problem, 400, 9):
        for bank in (math.nan, float(rng.uniform(-1.0, 1.0))):
            value, on = energy_read.read(s, *args, fixed, bank)
            for first in rng.choice(n_c, 3, replace=False):
                warm[4] = first
                assert energy_read.read(s, *args, warm, bank) == (value, on), (s, first)
                assert _same(warm[:4], fixed), (s, first, warm, fixed)
                assert 0 <= warm[4] < n_c and warm[4] == int(warm[4])
            for bound in (value, np.nextafter(value, math.inf), value + 0.05):
                warm[4] = rng.integers(n_c)
                got, _on = energy_read.read(s, *args, warm, bank, bound)
                assert (got < bound) == (value < bound), (s, bound, got, value)
                stopped += bool(np.isnan(warm[:4]).all())
    assert stopped >= 100, stopped  # readings did stop


def test_the_compiled_look_ahead_is_the_steps_and_the_reading_one_by_one(small):
    """SafetyController's nominal look-ahead on an energy-aware envelope (one compiled call,
    _held_margin_exceeds) against its definition, RK4 steps of look_ahead_s / 6 and then
    Envelope.margin > threshold, at the look-ahead state's own margin and the float below
    it (so that any difference in that state shows), over states from near the ground to
    the top of the domain."""
    from testbed.pointmass import rk4_step
    from testbed.safety import SafetyController, _held_margin_exceeds
    problem, env, _path, _file = small
    controller = SafetyController(env, problem, 0.0, 0.005, lead_s=0.6, look_ahead_s=3.0)
    assert controller._held is not None  # the compiled path's buffers
    pm, rng = problem.point_mass(), np.random.default_rng(12)
    checked = 0
    for s in _random_states(problem, 400, 13):
        command, wind = (float(rng.uniform(0.0, 0.35)), float(rng.uniform(-1.0, 1.0))), (4.0, -6.0)
        look = s
        for _ in range(6):
            look = rk4_step(pm, look, *command, *wind, 0.5)
        margin = env.margin(look)
        thresholds = [-0.3, 0.0]
        if math.isfinite(margin):
            thresholds += [margin, np.nextafter(margin, -math.inf)]
            checked += 1
        for threshold in thresholds:
            got = _held_margin_exceeds(pm, s, *command, *wind, 6, 0.5, env._fast_sign, env._energy_args,
                                       *controller._held, threshold)
            assert got == (margin > threshold), (s, threshold)
    assert checked >= 100, checked


def test_the_controllers_decisions_are_those_of_its_margins(small):
    """SafetyController.decide with the lead and the look-ahead against the rule written out
    on whole evaluations: take over unless the present margin, the margin at the predicted
    state and the look-ahead's are all above the threshold (margin, margin + hysteresis
    while intervening), and fly the predicted state's command (the present's once the
    prediction is below the runway), with the same interventions. Over a sequence of states
    inside (a steady glide command), outside and on the last 140 ft (random commands), so
    that it takes over and hands back, the terminal value is read and predictions fall
    below the runway; half of the decisions follow a worst_wind at the same state, as in the
    worst-case wind mode. The prediction carries the attitude's motion (random rates) on
    through the inner loop (safety.predict, commanded to the present attitude). This
    coarse envelope is shallow (margins up to about 0.02): threshold 0, hysteresis 0.005."""
    from testbed.safety import Policy, SafetyController
    problem, env, _path, _file = small
    controller = SafetyController(env, problem, 0.0, 0.005, lead_s=0.6, look_ahead_s=3.0)
    policy = Policy(env, problem)
    rng = np.random.default_rng(8)
    pool = rng.uniform([800.0, -10000.0, -300.0, 190 * FPS_PER_KT, math.radians(-12.0), -0.09],
                       [1800.0, -4000.0, 300.0, 230 * FPS_PER_KT, math.radians(-6.0), 0.09], (3000, 6))
    margins = env.margin(pool)
    inside, outside = pool[margins > 0.0], pool[~(margins > 0.0)]
    low = rng.uniform([5.0, -3000.0, -200.0, 170 * FPS_PER_KT, math.radians(-8.0), -0.1],
                      [140.0, 0.0, 200.0, 210 * FPS_PER_KT, math.radians(-2.0), 0.1], (600, 6))
    assert len(inside) >= 20, len(inside)
    flips, cleared, below = decide_against_the_rule(controller, env, policy, problem, rng, inside,
                                                    (outside, low), (0.06, 0.0), 500)
    assert flips >= 20 and 20 <= cleared <= 480 and below >= 5, (flips, cleared, below)
    # every decision after the first called the compiled kernel straight (safety._direct)
    from testbed.safety import _decide_energy
    decision = controller.policy._entries[_decide_energy]
    assert not isinstance(decision, nb.core.dispatcher.Dispatcher), decision


def test_the_value_lands_in_its_own_model_from_inside(small):
    """From inside states, the march's own model flown with the plan read at every level
    against the plan's worst wind corner lands within every limit."""
    problem, env, _path, _file = small
    args = envelope.energy_read_args(env)
    t = problem.touchdown
    rng = np.random.default_rng(5)
    starts = rng.uniform([800.0, -10000.0, -300.0, 190 * FPS_PER_KT, math.radians(-12.0), -0.09],
                         [1800.0, -4000.0, 300.0, 230 * FPS_PER_KT, math.radians(-6.0), 0.09], (3000, 6))
    # the coarse grid's envelope is shallow here (margins up to about 0.02: the touchdown
    # sink's margin is part of the target): closer to its boundary is the harder check
    inside = starts[env.margin(starts) > 0.005][:15]
    assert len(inside) >= 5, len(inside)
    for s in inside:
        td, _margins = fly_model(s, args)
        assert td is not None, s
        x, y, v, sink, psi = td
        assert abs(x) <= t.x_half_ft and abs(y) <= t.y_half_ft and abs(psi) <= t.psi_half_rad, (s, td)
        assert t.min_speed_fps <= v <= t.max_speed_fps and sink <= t.max_sink_fps, (s, td)
    

def test_the_pictures_projection_agrees_with_the_controllers_reading(small):
    """The pictures' projection (best V node, then interpolated) against the controller's
    reading (testbed.energy_read: the march's step from the level below) at every V node,
    best kept: measured 93.5 % agreement on random positions, 97 % away from the
    boundary (|reading| > 0.1)."""
    _problem, env, _path, _file = small
    args = envelope.energy_read_args(env)
    rng = np.random.default_rng(4)
    states = np.zeros((2000, 6))
    states[:, 0] = rng.uniform(0.0, 1500.0, len(states))  # the coarse envelope ends near 1,500 ft
    states[:, 1] = rng.uniform(-12000.0, 3000.0, len(states))
    states[:, 2] = rng.uniform(-5000.0, 5000.0, len(states))
    states[:, 5] = rng.uniform(-math.pi, math.pi, len(states))
    pictured = slow_slices.slow_margins(env, states)
    read = np.full(len(states), -np.inf)
    for v in env.slow.grid.coordinate_vectors[4]:
        at = states.copy()
        at[:, 3] = v
        read = np.maximum(read, energy_read.reads(at, *args))
    agree = (pictured >= 0.0) == (read >= 0.0)
    assert np.all(np.isfinite(pictured)) and 0.02 < np.mean(read >= 0.0) < 0.5
    assert np.mean(agree) > 0.9 and np.mean(agree[np.abs(read) > 0.1]) > 0.95


def test_the_pictures_projection_is_made_on_the_nodes_it_reads(small):
    """slow_margins projects over V only the block of nodes its points need
    (slow_slices._covering_block): the same margins as the projection of the whole value,
    to rounding, NaN where it is NaN: on a rerun-recording slice (y = 0, psi = 0), an (x,
    y) slice at one height, random states (the whole periodic psi axis), states at the psi
    seam, off the x and y axes, and a NaN state."""
    _problem, env, _path, _file = small
    grid = env.slow.grid
    whole = reach.ValueFunction(reach.Grid(grid.lo[:4], grid.hi[:4], grid.shape[:4], periodic=(3,)),
                                env.slow.values.min(axis=4), dict(env.slow.metadata, speed_axis=False))
    levels_ft = np.asarray(env.slow.metadata["levels_ft"], dtype=np.float64)
    rng = np.random.default_rng(21)
    x, h = np.meshgrid(np.linspace(-12000.0, 3000.0, 61), np.linspace(0.0, 1500.0, 41))
    profile = np.zeros((x.size, 6))
    profile[:, 0], profile[:, 1] = h.ravel(), x.ravel()
    x, y = np.meshgrid(np.linspace(-12000.0, 3000.0, 41), np.linspace(-4000.0, 4000.0, 41))
    plan = np.zeros((x.size, 6))
    plan[:, 0], plan[:, 1], plan[:, 2], plan[:, 5] = 600.0, x.ravel(), y.ravel(), 0.3
    scattered = np.zeros((500, 6))
    scattered[:, 0] = rng.uniform(0.0, 1500.0, 500)
    scattered[:, 1] = rng.uniform(-12000.0, 3000.0, 500)
    scattered[:, 2] = rng.uniform(-5000.0, 5000.0, 500)
    scattered[:, 5] = rng.uniform(-math.pi, math.pi, 500)
    seam = scattered[:50].copy()
    seam[:, 5] = rng.choice([-1.0, 1.0], 50) * rng.uniform(math.pi - 0.05, math.pi, 50)
    off = scattered[:40].copy()
    off[:20, 1], off[20:, 2] = 1e6, -1e6
    odd = scattered[:3].copy()
    odd[1, 1] = np.nan
    far = scattered[:5].copy()  # a block past the axis' end at once, however far (no cell-by-cell search)
    far[:, 1] = 1e12
    for states in (profile, plan, scattered, seam, off, odd, far):
        points = env.grid_state(states)[:, [0, 1, 2, 5]]
        points[:, 0] = np.interp(states[:, 0], levels_ft, grid.coordinate_vectors[0])
        expected = -np.asarray(whole.value(points), dtype=np.float64)
        got = slow_slices.slow_margins(env, states)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9, equal_nan=True)
    assert np.isnan(slow_slices.slow_margins(env, off)).all() and np.isnan(slow_slices.slow_margins(env, far)).all()


def _with_values(env, values):
    slow = reach.ValueFunction(env.slow.grid, values.astype(np.float32), env.slow.metadata)
    return envelope.Envelope(env.fast, slow, None, env.meta)


def test_the_volume_share_weighs_heights_by_their_levels(small):
    """safe_share on made-up values: everything inside is 1; inside at one V node only is
    still 1 (some airspeed); inside on the levels up to h_j is the share of the height
    their cells cover, (h_j + h_j+1) / 2 over the ceiling."""
    problem, env, _path, _file = small
    inside, outside = -np.ones(env.slow.grid.shape), np.ones(env.slow.grid.shape)
    assert slow_slices.safe_share(_with_values(env, inside), problem) == pytest.approx(1.0)
    one_speed = outside.copy()
    one_speed[..., 3] = -1.0
    assert slow_slices.safe_share(_with_values(env, one_speed), problem) == pytest.approx(1.0)
    levels = np.array(env.slow.metadata["levels_ft"])
    j = int(np.searchsorted(levels, 0.4 * problem.domain.max_altitude_ft))
    low = outside.copy()
    low[: j + 1] = -1.0
    share = slow_slices.safe_share(_with_values(env, low), problem)
    assert share == pytest.approx(0.5 * (levels[j] + levels[j + 1]) / problem.domain.max_altitude_ft)


def test_the_rerun_slice_lies_on_the_boundary(small):
    _problem, env, _path, _file = small
    points = envelope_slice(env)
    assert len(points) > 10 and np.all(points[:, 0] >= 0.0) and np.all(points[:, 2] == 0.0)
    states = np.column_stack([points[:, :3], np.zeros((len(points), 3))])
    margins = slow_slices.slow_margins(env, states)
    # sampled at the levels and at the x nodes (two a cell), the margin is linear between
    # samples: the crossings are exact (to the 1e-9 cell the sampling keeps off the edges)
    assert np.all(np.isfinite(margins)) and np.max(np.abs(margins)) < 1e-5


def test_jsbsim_flies_the_energy_aware_envelope_with_the_controller(small, tmp_path):
    """A careless-pilot flight guarded by the controller reading the energy-aware value:
    it starts inside with the margin, and the margin is read (finite) all the way down."""
    _problem, _env, _path, file = small
    path = tmp_path / "fly.toml"
    path.write_text(SMALL.replace("[initial]\n", '[initial]\ndistribution = "inside"\nmargin = 0.01\n')
                    + '[guidance]\nnominal = "pilot"\n[controller]\nenabled = true\n')
    scn = scenario.load(path)
    env, env_file, loaded = envelope.compute_or_load(envelope.Problem.from_scenario(scn), file.parent,
                                                     progress=lambda _m: None)
    assert loaded and env_file == file
    row = fly_run(scn, 0, None, env, env_file, log_mcap=False)
    assert row["grp"] == "inside" and row["margin0"] >= 0.01
    assert np.isfinite(row["min_margin"]) and row["sim_s"] > 10.0


def test_the_plan_is_wings_level_in_the_bands_that_end_near_the_ground(small):
    """Wing-tip clearance ([envelope] wings_level_below_ft): a band that ends below it is
    flown wings level, higher bands may bank. Read at random off-centre, off-heading states
    (where a turn is what the plan wants) inside each kind of band."""
    problem, env, _path, _file = small
    wings_level_ft = problem.spec["wings_level_below_ft"]
    args = envelope.energy_read_args(env)
    assert args[8][5] == wings_level_ft == 20.0  # the reading's limits carry the scenario's height
    levels = np.array(env.slow.metadata["levels_ft"])
    above = levels[levels >= wings_level_ft - 1e-6]
    rng = np.random.default_rng(9)

    def plan_banks(h_lo, h_hi):
        plan, banks = np.zeros(4), []
        for _ in range(300):
            s = np.array([rng.uniform(h_lo, h_hi), rng.uniform(-3000.0, -200.0), rng.uniform(-150.0, 150.0),
                          rng.uniform(180.0, 215.0) * FPS_PER_KT, math.radians(-3.0), rng.uniform(-0.3, 0.3)])
            energy_read.read(s, *args, plan)
            banks.append(plan[1])
        return np.array(banks)

    assert np.all(plan_banks(1.0, wings_level_ft - 1.0) == 0.0)
    higher = plan_banks(above[1] + 1.0, above[3])
    assert np.any(higher != 0.0)



def test_the_plan_is_no_steeper_than_the_final_approach_in_the_bands_that_end_low(small):
    """The final-approach rule (energy_slow.FINAL_MIN_GAMMA_RAD below FINAL_BELOW_FT): a
    band that ends below FINAL_BELOW_FT plans no steeper a flight path; the bands above
    it may (read at random states: far from the runway for their height, where steep is
    what the plan wants)."""
    from testbed.energy_slow import FINAL_BELOW_FT, FINAL_MIN_GAMMA_RAD

    _problem, env, _path, _file = small
    args = envelope.energy_read_args(env)
    levels = np.array(env.slow.metadata["levels_ft"])
    rng = np.random.default_rng(4)

    def plan_gammas(h_lo, h_hi):
        plan, gammas = np.zeros(4), []
        for _ in range(400):
            h = rng.uniform(h_lo, h_hi)
            s = np.array([h, rng.uniform(-6.0, -2.0) * h, rng.uniform(-100.0, 100.0),
                          rng.uniform(180.0, 215.0) * FPS_PER_KT, math.radians(-10.0), rng.uniform(-0.05, 0.05)])
            value, _on = energy_read.read(s, *args, plan)
            if value < 1.0:  # some pseudo-control can fly
                gammas.append(plan[0])
        return np.array(gammas)

    low = plan_gammas(1.0, FINAL_BELOW_FT - 1.0)
    assert low.size > 50 and np.all(low >= FINAL_MIN_GAMMA_RAD - 1e-12)
    above = levels[levels > FINAL_BELOW_FT + 1e-6]
    high = plan_gammas(above[0] + 1.0, above[3])
    assert high.size > 50 and np.any(high < FINAL_MIN_GAMMA_RAD)

def test_the_pruned_band_search_is_the_exhaustive_minimax():
    """glide_band_speed's pruning (best-first order, corners stopped at the best so far,
    the search stopped at the constraint) changes no value: on random values and tables it
    equals its exhaustive search exactly, and both equal a plain min over controls and
    sides of the max over wind corners of quad at each arc's end (direct trigonometry)."""
    from testbed.energy_slow import _arc, glide_band_speed, quad

    rng = np.random.default_rng(3)
    n_x, n_y, n_p, n_v, n_c = 7, 6, 12, 4, 9
    axes = np.array([200.0, -40.0, 8.0, n_x, 200.0, -20.0, 8.0, n_y, -math.pi, 2 * math.pi / n_p, n_p,
                     300.0, 20.0, n_v])
    xs = 200.0 * np.sinh((axes[1] + axes[2] * np.arange(n_x)) / 200.0)
    ys = 200.0 * np.sinh((axes[5] + axes[6] * np.arange(n_y)) / 200.0)
    psis = -math.pi + axes[9] * np.arange(n_p)
    v_old = rng.normal(0.0, 1.0, (n_x, n_y, n_p, n_v))
    ok = rng.uniform(size=(n_v, n_c)) < 0.8
    dpsi = np.where(np.arange(n_c) % 3 == 0, 0.0, rng.uniform(0.01, 0.4, (n_v, n_c)))
    v_end = rng.uniform(300.0, 360.0, (n_v, n_c))
    t_band = rng.uniform(0.5, 3.0, (n_v, n_c))
    cot = rng.uniform(2.0, 40.0, n_c)
    wind = np.array([-15.0, 5.0, -6.0, 9.0])
    constraint = rng.normal(-1.5, 1.0, (n_x, n_y, n_p))
    ds = 20.0
    out = {}
    for prune in (True, False):
        out[prune] = np.empty_like(v_old)
        glide_band_speed(v_old, xs, ys, psis, axes, ok, v_end, dpsi, t_band, cot, ds, wind, constraint, out[prune], prune)
    assert np.array_equal(out[True], out[False])
    for _ in range(60):
        i, j, k, l = rng.integers(n_x), rng.integers(n_y), rng.integers(n_p), rng.integers(n_v)
        if constraint[i, j, k] > 0.0:
            assert out[True][i, j, k, l] == v_old[i, j, k, l]
            continue
        best = math.inf
        for c in range(n_c):
            for side in ((0,) if dpsi[l, c] == 0.0 else (-1, 1)):
                if ok[l, c]:
                    x1, y1, p1 = _arc(xs[i], ys[j], psis[k], cot[c] * ds, side * dpsi[l, c])
                    best = min(best, max(quad(v_old, x1 + wind[a] * t_band[l, c], y1 + wind[2 + b] * t_band[l, c], p1,
                                              v_end[l, c], axes) for a in (0, 1) for b in (0, 1)))
        expected = max(best if best < math.inf else 1.0, constraint[i, j, k])
        assert out[True][i, j, k, l] == pytest.approx(expected, abs=1e-9)


ENERGY_PILOT_RUNS = range(12)


@pytest.fixture(scope="module")
def energy_pilot_rows(small, tmp_path_factory):
    """Rows of the same seeded inside starts (margin 0.01) flown by the careless pilot in
    JSBSim against the energy-aware envelope, the controller on (with quickstart.toml's
    3 s look-ahead) and off, under sampled winds inside the bound and the worst-case wind."""
    _problem, _env, _path, file = small
    root = tmp_path_factory.mktemp("energy-pilot")
    out = {}
    for wind in ("sampled", "worst-case"):
        for on in (True, False):
            path = root / f"pilot-{wind}-{on}.toml"
            path.write_text(SMALL.replace("[initial]\n", '[initial]\ndistribution = "inside"\nmargin = 0.01\n')
                            .replace("[campaign]\nruns = 4", "[campaign]\nruns = 30\nseed = 11")
                            + f'[guidance]\nnominal = "pilot"\n[controller]\nenabled = {str(on).lower()}\n'
                            f'look_ahead_s = 3.0\n[wind_sampling]\nmode = "{wind}"\nclip_to_bound = true\n')
            scn = scenario.load(path)
            env, env_file, loaded = envelope.compute_or_load(envelope.Problem.from_scenario(scn), file.parent,
                                                             progress=lambda _m: None)
            assert loaded and env_file == file
            out[wind, on] = [fly_run(scn, k, None, env, env_file, log_mcap=False) for k in ENERGY_PILOT_RUNS]
    return out


WORST_CASE_GAP = pytest.mark.xfail(strict=True, reason=(
    "measured on this coarse energy-aware envelope (terminal march below 120 ft, wings level below 20 ft, the whole "
    "box and heading limit aimed for, as SMALL says; margins up "
    "to about 0.02): of these 12 starts the controller lands all 12 under sampled winds and 11 under the worst-case "
    "wind (the miss x, 116 ft long) since the readings' descents come from the envelope's table (stop 27; 10 "
    "before, misses 116 and 127 ft long, since the lead carries the attitude's motion through the inner loop, "
    "stop 23); careless-pilot.toml lands 2,396 of 2,400 over seeds 11 to 16 and both winds "
    "(README, 'What the envelope does not yet do')"))


@pytest.mark.parametrize("wind", ["sampled", pytest.param("worst-case", marks=WORST_CASE_GAP)])
def test_pilot_inside_the_energy_aware_envelope_with_the_controller_lands(energy_pilot_rows, wind):
    assert_every_inside_run_landed(energy_pilot_rows[wind, True], 0.01)


def test_the_controller_on_the_energy_aware_envelope_lands_more_than_the_pilot_alone(energy_pilot_rows):
    """The same starts, winds and pilot commands (draws depend on seed and run only): the
    pilot alone fails clearly more often, by at least a quarter of the runs."""
    for wind in ("sampled", "worst-case"):
        on, off = energy_pilot_rows[wind, True], energy_pilot_rows[wind, False]
        assert [r["x0_ft"] for r in on] == [r["x0_ft"] for r in off]
        landed_on, landed_off = sum(r["landed"] for r in on), sum(r["landed"] for r in off)
        assert landed_on - landed_off >= len(on) // 4, (wind, landed_on, landed_off)
        assert any(r["interventions"] > 0 for r in on)


def _four_d_args(args):
    """energy_read arguments with the terminal part left out: the 4-D march's reading."""
    return args[:12] + envelope.terminal_read_args(None, args[2], args[0].dtype) + args[15:]


def test_the_terminal_value_is_stored_below_its_top_and_the_march_above_takes_the_best_gamma(small):
    problem, env, _path, _file = small
    term = env.terminal
    top = problem.spec["gamma_state_below_ft"]
    levels = term.metadata["levels_ft"]
    assert levels[0] == 0.0 and top - 50.0 < levels[-1] <= top and term.values.shape[-1] == term.metadata["gamma_axis_rad"][2]
    slow_levels = env.slow.metadata["levels_ft"]
    for k, h in enumerate(levels[1:], start=1):
        np.testing.assert_array_equal(env.slow.values[slow_levels.index(h)], term.values[k].min(axis=-1))


def test_the_terminal_reading_knows_the_vehicle_cannot_float_to_the_box(small):
    """The JSBSim state that motivated testbed.energy_terminal (careless-pilot.toml
    run 182): 1.4 ft up, 144 ft short, gamma -3.4 deg, 185 kt, on the centreline. The 4-D
    reading flies its last band at -1 deg, 80 ft of ground, and calls it inside; from the
    state's own gamma the vehicle covers about 24 ft, and the terminal reading calls it
    outside. At -1 deg itself both agree it reaches the box."""
    _problem, env, _path, _file = small
    args, plan = envelope.energy_read_args(env), np.zeros(4)
    short = _state(1.4, -144.0, 185.0, -3.4)
    assert energy_read.read(short, *_four_d_args(args), plan)[0] < 0.0
    assert energy_read.read(short, *args, plan)[0] > 0.0
    floating = _state(1.4, -144.0, 185.0, -1.0)
    assert energy_read.read(floating, *args, plan)[0] < 0.0


def test_where_no_pseudo_control_meets_the_limits_the_plan_is_the_hardest_flare(small):
    """A terminal state from which no pseudo-control meets the touchdown limits (10 ft up,
    -10 deg at 200 kt: 59 ft/s of sink) reads outside, and its plan is the shallowest
    target gamma wings level with no wind corner, not the state's own gamma held (a JSBSim
    trace, careless-pilot.toml with wings level below 60 ft, run 27, flew that
    into the runway at 28 ft/s: the lead's predicted state was such a state); the
    command there asks for more alpha than holding gamma."""
    from testbed.energy_slow import OUTSIDE, controls
    from testbed.pointmass import alpha_for_lift, lift_drag_gravity
    from testbed.safety import Policy

    problem, env, _path, _file = small
    args, plan = envelope.energy_read_args(env), np.full(4, np.nan)
    s = _state(10.0, -50.0, 200.0, -10.0)
    assert energy_read.read(s, *args, plan)[0] >= OUTSIDE
    assert (plan[0], plan[1], plan[2], plan[3]) == (controls()[0].max(), 0.0, 0.0, 0.0)
    d, pm = problem.domain, problem.point_mass()
    g = lift_drag_gravity(pm, s[0], s[3], 0.0)[2]
    hold = alpha_for_lift(pm, s[0], s[3], g * math.cos(s[4]), d.min_alpha_rad, d.max_alpha_rad)
    alpha, bank, _margin = Policy(env, problem).evaluate(s)
    assert alpha > hold + math.radians(2.0) and bank == 0.0


def test_the_plan_nearest_the_actual_attitude_keeps_the_margin(small):
    """energy_read.PLAN_TIE: given the actual bank, the plan is the pseudo-control within
    the tie of the best nearest the vehicle's bank and flight-path angle, the latter taken
    as no steeper than PLAN_TIE_STEEPEST_RAD (|bank - actual| + PLAN_TIE_GAMMA_WEIGHT
    |gamma - max(actual, steepest)|); the value read (the margin) is the best's either way.
    Checked at random low states, diving ones among them, against the plan read without a
    bank (the best): the same value, a plan no further from the attitude so measured, a
    different bank somewhere, somewhere the best's bank with a gamma nearer the vehicle's
    (the flight-path part of the tie), and diving states whose plan is not the best's."""
    _problem, env, _path, _file = small
    args = envelope.energy_read_args(env)
    rng = np.random.default_rng(12)
    plain, near, bank_changed, gamma_nearer, steep_tied = np.zeros(4), np.zeros(4), 0, 0, 0
    w, steepest = energy_read.PLAN_TIE_GAMMA_WEIGHT, energy_read.PLAN_TIE_STEEPEST_RAD
    for k in range(600):
        h = rng.uniform(25.0, 1500.0)
        gamma = rng.uniform(-8.0, -2.0) if k % 3 else rng.uniform(-25.0, -10.0)
        s = np.array([h, rng.uniform(-8.0, -3.0) * h, rng.uniform(-300.0, 300.0), rng.uniform(180.0, 215.0) * FPS_PER_KT,
                      math.radians(gamma), rng.uniform(-0.3, 0.3)])
        bank = math.radians(rng.choice([-60.0, -30.0, 0.0, 30.0, 60.0]))
        v_plain, _on = energy_read.read(s, *args, plain)
        v_near, _on = energy_read.read(s, *args, near, bank)
        assert v_near == v_plain
        reference = max(s[4], steepest)
        d_near = abs(near[1] - bank) + w * abs(near[0] - reference)
        d_plain = abs(plain[1] - bank) + w * abs(plain[0] - reference)
        assert d_near <= d_plain + 1e-12, (s, near, plain)
        bank_changed += near[1] != plain[1]
        gamma_nearer += near[1] == plain[1] and abs(near[0] - s[4]) < abs(plain[0] - s[4])
        steep_tied += s[4] < steepest and not np.array_equal(near, plain)
    assert bank_changed > 0 and gamma_nearer > 0 and steep_tied > 0, (bank_changed, gamma_nearer, steep_tied)


def test_the_plans_lift_is_sized_for_the_actual_bank(small):
    """The energy-aware command's vertical lift at the vehicle's actual bank
    (safety._decomposition_speed's bank_now): banked 40 deg while the plan is wings level
    (below [envelope] wings_level_below_ft), the command asks for more alpha than at the
    plan's bank, as the lift divided by cos(40 deg) needs, or the box's maximum."""
    from testbed.pointmass import alpha_for_lift, lift_drag_gravity
    from testbed.safety import GAMMA_GAIN_PER_S, Policy

    problem, env, _path, _file = small
    policy = Policy(env, problem)
    d, pm = problem.domain, problem.point_mass()
    s = _state(12.0, -600.0, 190.0, -3.0)
    alpha_plain, bank_plain, _m = policy.evaluate(s)
    gamma_star = policy._plan[0]
    alpha_banked, bank_banked, _m = policy.evaluate(s, math.radians(40.0))
    assert bank_plain == bank_banked == 0.0
    g = lift_drag_gravity(pm, s[0], s[3], 0.0)[2]
    want = (s[3] * GAMMA_GAIN_PER_S * (gamma_star - s[4]) + g * math.cos(s[4])) / math.cos(math.radians(40.0))
    assert alpha_banked == pytest.approx(alpha_for_lift(pm, s[0], s[3], want, d.min_alpha_rad, d.max_alpha_rad))
    assert alpha_banked > alpha_plain or alpha_banked == d.max_alpha_rad


def test_the_descent_table_holds_the_descents_and_the_marchs_own(small):
    """testbed.descent_table: nodes of the envelope's table are energy_slow.descend at their
    drop and airspeed, and at each band's whole drop and the V axis's nodes the march's own
    band tables (energy_slow.band_tables, wherever the march could fly the pseudo-control)."""
    from testbed import descent_table as dt, energy_slow as es
    problem, env, _path, _file = small
    good, flight, axes = env.descents()
    args = envelope.energy_read_args(env)
    levels, pm, limits = args[1], args[3], args[8]
    gammas, mus = es.controls()
    rng = np.random.default_rng(31)
    for _ in range(300):
        b, j, l, c = (int(rng.integers(n)) for n in good.shape)
        lo, hi = levels[b], levels[b + 1]
        ds = hi - lo if j == dt.DROP_NODES - 1 else (hi - lo) * j / (dt.DROP_NODES - 1)
        v0 = axes[0] + axes[1] * l
        ok, ve, dp, tt = es.descend(pm, es.band_air(pm, lo + ds, ds), ds, v0, gammas[c], mus[c], *limits[:4])
        assert good[b, j, l, c] == ok and np.allclose(flight[b, j, l, c], (ve, dp, tt), rtol=1e-12, atol=1e-9)
    grid, fast_args, fmaps = env.slow.grid, envelope.queries.lookup_args(env.fast), envelope.fast_maps(problem)
    v_nodes = grid.coordinate_vectors[4]
    compared = 0
    for b in range(2, len(levels) - 1, 3):  # bands above the runway
        lo, hi = levels[b], levels[b + 1]
        ok, v_end, dpsi, t = es.band_tables(pm, fast_args, fmaps, hi, hi - lo, v_nodes, gammas, mus, *limits[:4],
                                            lo <= 1e-6, limits[4], limits[5])
        table = flight[b, -1, ::dt.SPEED_REFINE]
        assert np.all(good[b, -1, ::dt.SPEED_REFINE][ok] == 1)
        for k, got in enumerate((v_end, dpsi, t)):
            np.testing.assert_allclose(table[..., k][ok], got[ok], rtol=1e-12, atol=1e-9)
        compared += int(ok.sum())
    assert compared > 1000, compared


def test_the_tabled_reading_is_the_flown_one_to_its_interpolation(small):
    """Readings with the descent table against readings that fly every descent
    (energy_read_args(tabled=False): the march's step itself) over the domain: the same
    value at the table's nodes (states on a level, at the V axis's nodes), and elsewhere,
    within one unit of the boundary (the box's tolerances), within the interpolation's
    error and on the same side of it. Measured here: 99th percentile 0.0019, largest
    0.0075; on quickstart.toml's finer levels, 20,000 random states: 8e-4 and 0.013 over
    all the states. Deep outside (values beyond 5: arcs of up to 17,000 ft at -1 deg
    across wide bands) the values differ by a few per cent (docs/controller.md)."""
    problem, env, _path, _file = small
    tabled, flown = envelope.energy_read_args(env), envelope.energy_read_args(env, tabled=False)
    approach = np.random.default_rng(35).uniform([150.0, -10000.0, -300.0, 190 * FPS_PER_KT, -0.2, -0.09],
                                                 [1800.0, -2000.0, 300.0, 230 * FPS_PER_KT, -0.1, 0.09], (2000, 6))
    states = np.concatenate([_random_states(problem, 3000, 33), approach])
    states = states[states[:, 0] > env.terminal.metadata["levels_ft"][-1] + 1.0]  # the terminal reading flies its own
    a, b = energy_read.reads(states, *tabled), energy_read.reads(states, *flown)
    assert np.array_equal(np.isnan(a), np.isnan(b))
    near = np.isfinite(a) & (np.abs(b) < 1.0)
    diff = np.abs(a - b)[near]
    assert near.sum() > 800 and np.quantile(diff, 0.99) < 5e-3 and diff.max() < 0.02, (np.quantile(diff, 0.99), diff.max())
    assert np.all((a[near] > 0.0) == (b[near] > 0.0)) and np.sum(b[near] > 0.0) >= 50, np.sum(b[near] > 0.0)
    levels = np.asarray(env.slow.metadata["levels_ft"])
    on = states[:500].copy()
    rng = np.random.default_rng(34)
    on[:, 0] = rng.choice(levels[levels > env.terminal.metadata["levels_ft"][-1] + 1.0], len(on))
    on[:, 3] = rng.choice(env.slow.grid.coordinate_vectors[4], len(on))
    np.testing.assert_allclose(energy_read.reads(on, *tabled), energy_read.reads(on, *flown), rtol=0, atol=1e-12)


def test_an_envelope_file_keeps_its_descent_table_and_a_damaged_one_is_refused(small, tmp_path):
    """The envelope file stores the descent table (loaded, not rebuilt: the same arrays as a
    build). A table of another shape or of another V axis than its slow value's (a
    compiled reading does not check its indices, and would read another axis at the wrong
    speeds) is refused: by the Envelope, and on load naming the file, its content hash
    made to match."""
    from testbed import arrayfile
    from testbed.errors import InputError
    _problem, env, _path, file = small
    loaded = envelope.load(file)
    assert loaded._descents is not None
    for got, built in zip(loaded.descents(), envelope.build_descents(env.slow, env.meta)):
        np.testing.assert_array_equal(got, built)
    good, flight, axes = loaded.descents()
    other_axis = axes.copy()
    other_axis[1] *= 2.0
    damaged = [(good[:, :-1].copy(), flight[:, :-1].copy(), axes), (good, flight, other_axis),
               (good, flight.astype(np.float32), axes)]
    for k, table in enumerate(damaged):
        with pytest.raises(ValueError, match="descent table"):
            envelope.Envelope(env.fast, env.slow, None, env.meta, env.terminal, table)
        arrays = {name: np.array(a) for name, a in arrayfile.read(file).items()}
        arrays["descent__good"], arrays["descent__flight"], arrays["descent__axes"] = table
        arrays["content_hash"] = np.array(envelope._hash_arrays(arrays))
        path = tmp_path / f"damaged-{k}.npz"
        with open(path, "wb") as f:
            arrayfile.write(f, arrays)
        with pytest.raises(InputError, match=f"damaged-{k}.npz.*descent table"):
            envelope.load(path)


def test_the_convergence_study_measures_the_energy_aware_slow_value(small):
    """`glideback envelope --convergence` on the default (energy-aware) envelope: its slow
    value has a V axis and stored height levels, so the slow rows take the volume that
    `glideback envelope` prints (slow_slices.safe_share), which safe_volume's 4-D weights
    cannot (it raised TypeError before stop 29). The size that is the scenario's own grid
    gives its envelope's share; a finer x-y grid gives another."""
    from testbed import convergence
    problem, env, _path, file = small
    own = tuple(problem.spec["slow_grid"])
    rows = convergence.study(problem, file.parent, fast_sizes=(), slow_sizes=(own, (13, 25, 19, 48)),
                             progress=lambda _m: None)  # the fixture's cache: its own grid loads
    assert [r["problem"] for r in rows] == ["slow", "slow"] and len(rows[0]["grid"]) == 5 and rows[0]["loaded"]
    assert rows[0]["volume"] == pytest.approx(slow_slices.safe_share(env, problem), abs=1e-12)
    assert 0.0 < rows[1]["volume"] < 1.0 and rows[1]["change"] == pytest.approx(rows[1]["volume"] - rows[0]["volume"])
