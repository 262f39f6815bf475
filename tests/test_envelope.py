"""The reach-avoid envelope: physics sanity, an independent reference for the fast
problem, robustness to the wind bound, and the cache (issue 4's checks, on coarse grids)."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from testbed import envelope, scenario
from testbed.landing_search import landable
from testbed.units import FPS_PER_KT

from conftest import CANNOT_LAND, state6

KT = FPS_PER_KT
DEG = math.radians(1.0)



def test_the_margin_of_one_state_is_the_margin_of_the_array(coarse):
    """Envelope.margin has a one-state path (for the controller) and an array path; they
    agree to round-off, NaN (off a grid) included, over random states of the domain."""
    _path, _scn, problem, env, _file = coarse
    d = problem.domain
    states = np.random.default_rng(3).uniform(
        [0.0, d.min_x_ft, -d.max_abs_y_ft, d.min_speed_fps, -0.5, -math.pi],
        [d.max_altitude_ft, d.max_x_ft, d.max_abs_y_ft, d.max_speed_fps, 0.2, math.pi], (3000, 6))
    one = np.array([env.margin(s) for s in states])
    assert np.isnan(one).any() and not np.isnan(one).all()  # the check covers both cases
    np.testing.assert_allclose(one, env.margin(states), rtol=0, atol=1e-9, equal_nan=True)


def test_the_aimed_touchdown_box_ends_short_of_the_far_end_inside_the_heading_limit():
    """[envelope] long_margin_ft moves only the box's far end: x from -half to half - margin
    (in units of the half-length); heading_margin_deg tightens the heading limit on both
    sides (in units of the limit); the short end and y are as without them, and with 0 and
    0 it is the symmetric box."""
    t = scenario.load(scenario.PROJECT_ROOT / "scenarios" / "coarse-test.toml").touchdown
    x = np.array([-110.0, -100.0, -90.0, 0.0, 70.0, 75.0, 80.0, 100.0])
    zeros = np.zeros_like(x)
    aimed = envelope._touchdown_box(t, x, zeros, zeros, (25.0, 0.0))
    np.testing.assert_allclose(aimed, np.minimum(100.0 + x, 75.0 - x) / 100.0, atol=1e-12)
    assert list(aimed > 0.0) == [False, False, True, True, True, False, False, False]
    whole = envelope._touchdown_box(t, x, zeros, zeros, (0.0, 0.0))
    np.testing.assert_allclose(whole, (100.0 - np.abs(x)) / 100.0, atol=1e-12)
    off_y = envelope._touchdown_box(t, zeros, np.full_like(x, 95.0), zeros, (25.0, math.radians(2.5)))
    np.testing.assert_allclose(off_y, 0.05, atol=1e-12)  # the y term binds, as without the margins
    psi = np.radians([-9.0, -7.0, 0.0, 7.0, 7.5, 8.0, 9.0])
    heading = envelope._touchdown_box(t, np.zeros_like(psi), np.zeros_like(psi), psi, (0.0, math.radians(2.5)))
    np.testing.assert_allclose(heading, np.minimum(1.0, (7.5 - np.degrees(np.abs(psi))) / 10.0), atol=1e-12)
    assert list(heading > 1e-12) == [False, True, True, True, False, False, False]


def test_a_state_seconds_from_a_gentle_touchdown_is_inside(coarse):
    env = coarse[3]
    # 40 ft up, sinking 11 ft/s at 190 kt: touchdown in 3.6 s, 1,145 ft ahead in calm air,
    # 20 to 65 ft short of that in the bound's head- and tailwinds: inside the +/-100 ft box
    assert env.inside(state6(40.0, -1100.0, 0.0, 190.0, -2.0, 0.0))
    # 100 ft further out the worst headwind puts it 120 ft short of the threshold
    assert not env.inside(state6(40.0, -1200.0, 0.0, 190.0, -2.0, 0.0))


@pytest.mark.parametrize("state, why", CANNOT_LAND)
def test_states_that_cannot_land_are_outside(coarse, state, why):
    assert not coarse[3].inside(state), why


def test_the_envelope_is_neither_empty_nor_everything(coarse):
    """Of the fast grid, a good share is inside; of the starts around the glide path (the
    scenario's initial box), some but not all are inside."""
    _path, scn, _problem, env, _file = coarse
    fast_share = float(np.mean(env.fast.values <= 0.0))
    assert 0.05 < fast_share < 0.9, fast_share
    b = scn.raw["initial"]
    rng = np.random.default_rng(0)
    n = 4000
    starts = np.column_stack([rng.uniform(b[f"min_{k}"], b[f"max_{k}"], n) * f for k, f in (
        ("altitude_ft", 1.0), ("x_ft", 1.0), ("y_ft", 1.0), ("speed_kt", KT), ("gamma_deg", DEG), ("heading_deg", DEG))])
    share = float(np.mean(env.inside(starts)))
    assert 0.1 < share < 0.98, share


def test_the_fast_envelope_holds_only_states_a_flare_policy_can_land(coarse):
    """testbed.landing_search lands a state with some policy of a small flare family: an
    inner approximation of the true fast basin. States the envelope calls inside should
    (almost) all be landable by it, and the envelope should hold a good share of what the
    family can land (it converges towards it under refinement, see the README)."""
    _path, _scn, problem, env, _file = coarse
    d = problem.domain
    rng = np.random.default_rng(3)
    n = 1500
    states = np.column_stack([rng.uniform(0.0, d.max_altitude_ft, n), rng.uniform(d.min_speed_fps, d.max_speed_fps, n),
                              rng.uniform(d.min_gamma_rad, d.max_gamma_rad, n)])
    ok = landable(problem.point_mass(), states, d, problem.touchdown, d.max_altitude_ft)
    full = np.zeros((n, 6))
    full[:, 0], full[:, 3], full[:, 4] = states.T
    g = env.grid_state(full, gamma=True)[:, [0, 3, 4]]
    inside = env.fast.value(g) <= 0.0
    assert ok.mean() > 0.3
    unconfirmed = (inside & ~ok).sum() / inside.sum()
    captured = (inside & ok).sum() / ok.sum()
    assert unconfirmed < 0.02, unconfirmed
    assert captured > 0.4, captured


def test_a_larger_wind_bound_shrinks_the_envelope(coarse):
    _path, _scn, problem, env, _file = coarse
    windy = envelope.compute(dataclasses.replace(problem, wind_bound_sigmas=4.0), progress=lambda _m: None)
    calm_basin, windy_basin = env.slow.values <= 0.0, windy.slow.values <= 0.0
    assert windy_basin.sum() < calm_basin.sum()
    assert np.mean(windy_basin & ~calm_basin) < 1e-3  # (almost) a subset: more wind never helps


TINY = """\
[flight_domain]
max_altitude_ft = 1500.0
min_x_ft = -6000.0
max_x_ft = 2000.0
max_abs_y_ft = 3000.0
[envelope]
slow_speed_axis = false
fast_grid = [11, 11, 11]
slow_grid = [9, 9, 9, 8]
scheme = "first_order"
"""


def test_the_code_version_is_the_code_the_envelope_imports(tmp_path):
    """envelope.code_version hashes envelope.py and the testbed modules it imports,
    transitively (value_sources, derived from the import statements; stop 29 found a hand
    list missing queries.py, stretch.py, units.py and vehicle.py, whose edits reused stale
    envelopes): on a copy of the source tree, an edit to one of them changes it, an edit
    to an exempt module or to one the envelope does not import does not."""
    import shutil
    root = Path(envelope.__file__).resolve().parents[1]
    names = {path.name for path in envelope.value_sources()}
    assert {"envelope.py", "energy_slow.py", "pointmass.py", "queries.py", "stretch.py", "units.py", "vehicle.py"} <= names
    assert not names & set(envelope.CODE_VERSION_EXEMPT) and not names & {"safety.py", "report.py", "campaign.py"}
    shutil.copytree(root / "testbed", tmp_path / "testbed", ignore=shutil.ignore_patterns("__pycache__", "data"))
    base = envelope.code_version(tmp_path)
    assert base == envelope.code_version()
    for name, counts in (("stretch.py", True), ("units.py", True), ("envelope.py", True), ("energy_read.py", False),
                         ("errors.py", False), ("safety.py", False)):
        path = tmp_path / "testbed" / name
        text = path.read_text()
        path.write_text(text + "\n# an edit\n")
        assert (envelope.code_version(tmp_path) != base) == counts, name
        path.write_text(text)
    assert envelope.code_version(tmp_path) == base


def test_cache_reuses_only_a_matching_intact_envelope(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    cache = tmp_path / "cache"
    messages = []
    problem = envelope.Problem.from_scenario(scenario.load(path))
    first, file, loaded = envelope.compute_or_load(problem, cache, progress=messages.append)
    assert not loaded and file.exists()
    again, file2, loaded = envelope.compute_or_load(problem, cache, progress=messages.append)
    assert loaded and file2 == file
    state = state6(300.0, -2000.0, 0.0, 200.0, -6.0, 0.0)
    assert again.margin(state) == first.margin(state)

    path.write_text(TINY + "[touchdown]\nmax_sink_fps = 15.0\n")  # a changed constraint
    changed = envelope.Problem.from_scenario(scenario.load(path))
    _env, file3, loaded = envelope.compute_or_load(changed, cache, progress=messages.append)
    assert not loaded and file3 != file

    # a changed wind table recomputes, whether the file is new or the same file edited
    default_winds = (Path(envelope.__file__).parent / "data" / "winds_default.csv").read_text().splitlines()
    winds = tmp_path / "w.csv"
    winds.write_text("\n".join(default_winds) + "\n")
    path.write_text(TINY + "[wind]\nprofile = 'w.csv'\n")
    same_winds = envelope.Problem.from_scenario(scenario.load(path))
    _env, file5, loaded = envelope.compute_or_load(same_winds, cache, progress=messages.append)
    assert loaded and file5 == file  # the default table's numbers from another file: the same envelope
    header, *rows = default_winds
    winds.write_text("\n".join([header] + [",".join(f"{1.5 * float(v):g}" if k >= 3 else v
                                                       for k, v in enumerate(row.split(","))) for row in rows]) + "\n")
    gustier = envelope.Problem.from_scenario(scenario.load(path))  # sigmas 1.5 times the default's
    _env, file6, loaded = envelope.compute_or_load(gustier, cache, progress=messages.append)
    assert not loaded and file6 not in (file, file3)

    raw = bytearray(file.read_bytes())  # corrupt one byte in the middle of the file
    raw[len(raw) // 2] ^= 0xFF
    file.write_bytes(bytes(raw))
    messages.clear()
    _env, file4, loaded = envelope.compute_or_load(problem, cache, progress=messages.append)
    assert not loaded and file4 == file
    assert any("recomputing" in m and str(file) in m for m in messages), messages
    assert envelope.load(file).meta["key"] == problem.key()  # replaced by a good one


def test_a_slow_grid_that_does_not_resolve_the_touchdown_box_is_reported(tmp_path, coarse):
    """The reach-avoid target is the box at h = 0: a slow grid with fewer than
    MIN_BOX_NODES nodes across it along x or y, or within its heading limit along psi, is
    reported before any computing, and whenever its envelope is loaded (the schema's
    default grid has 1, 1 and 1)."""
    _path, _scn, problem, _env, _file = coarse
    assert envelope.unresolved_box(problem) is None  # 3 and 3
    (tmp_path / "default.toml").write_text('name = "d"\n')
    default = envelope.Problem.from_scenario(scenario.load(tmp_path / "default.toml"))
    message = envelope.unresolved_box(default)
    assert "slow grid (30, 30, 30, 30) has 1 node(s) along x, 1 along y and 1 along psi" in message, message
    assert "slow_grid" in message and "position_stretch_ft" in message
    # the box resolved, the heading limit not: 24 headings are 15 deg apart, one within +-10 deg
    coarse_text = (scenario.PROJECT_ROOT / "scenarios" / "coarse-test.toml").read_text()
    assert "slow_grid = [13, 33, 25, 48]" in coarse_text
    (tmp_path / "psi.toml").write_text(coarse_text.replace("slow_grid = [13, 33, 25, 48]", "slow_grid = [13, 33, 25, 24]"))
    message = envelope.unresolved_box(envelope.Problem.from_scenario(scenario.load(tmp_path / "psi.toml")))
    assert message is not None and "3 node(s) along x, 3 along y and 1 along psi" in message, message
    (tmp_path / "paper.toml").write_text('name = "p"\n[envelope]\nformulation = "paper"\n')
    paper = envelope.Problem.from_scenario(scenario.load(tmp_path / "paper.toml"))
    assert envelope.unresolved_box(paper) is None  # viability with cones: not a capture basin of the box
    (tmp_path / "tiny.toml").write_text(TINY)
    tiny = envelope.Problem.from_scenario(scenario.load(tmp_path / "tiny.toml"))
    expected = envelope.unresolved_box(tiny)
    assert expected is not None
    for loaded in (False, True):
        messages = []
        _env, _file, was_loaded = envelope.compute_or_load(tiny, tmp_path / "cache", progress=messages.append)
        assert was_loaded is loaded and messages[0] == expected


def test_a_value_that_did_not_converge_is_reported(tmp_path):
    """A reach-avoid solve that gives up at max_horizon_s leaves a value that is that
    horizon's, not the steady set: envelope.unconverged names it, and compute_or_load
    reports it whether it computes or loads the envelope; an envelope whose values
    converged gives no warning."""
    path = tmp_path / "short.toml"
    path.write_text(TINY.replace("[envelope]\n", "[envelope]\nmax_horizon_s = 10.0\nconvergence_window_s = 5.0\n"))
    short = envelope.Problem.from_scenario(scenario.load(path))
    for loaded in (False, True):
        messages = []
        env, _file, was_loaded = envelope.compute_or_load(short, tmp_path / "cache", progress=messages.append)
        assert was_loaded is loaded
        assert env.fast.metadata["converged"] is False and env.fast.metadata["horizon"] == pytest.approx(10.0)
        warnings = envelope.unconverged(env)
        assert len(warnings) == 1 and "fast value did not converge" in warnings[0] and "after 10 s" in warnings[0]
        assert "max_horizon_s" in warnings[0] and warnings[0] in messages, messages
    path.write_text(TINY)
    full = envelope.Problem.from_scenario(scenario.load(path))
    messages = []
    env, _file, _loaded = envelope.compute_or_load(full, tmp_path / "cache", progress=messages.append)
    assert env.fast.metadata["converged"] is True and envelope.unconverged(env) == []
    assert not any("did not converge" in m for m in messages)


@pytest.mark.xfail(strict=True, reason="known gap (README, 'What the envelope does not yet do'): the decomposition's "
                   "combined command lands 29 of 40 inside starts of this grid within every limit against the "
                   "worst-case wind and 7 of 40 in calm air (benchmarks/consistency.py); most of the rest touch down "
                   "over the sink limit, many short of the box")
def test_the_envelopes_own_control_lands_the_point_mass_from_inside(coarse):
    """Consistency: from states inside the envelope, the point-mass model flown with the
    envelope's optimal command against its worst-case wind lands within every limit."""
    from testbed.safety import Policy, fly_point_mass
    _path, _scn, problem, env, _file = coarse
    policy = Policy(env, problem)
    b = _scn.raw["initial"]
    rng = np.random.default_rng(7)
    starts = []
    for _draw in range(20000):
        if len(starts) == 6:
            break
        s = np.array([rng.uniform(b["min_altitude_ft"], b["max_altitude_ft"]), rng.uniform(b["min_x_ft"], b["max_x_ft"]),
                      rng.uniform(b["min_y_ft"], b["max_y_ft"]), rng.uniform(b["min_speed_kt"], b["max_speed_kt"]) * KT,
                      rng.uniform(b["min_gamma_deg"], b["max_gamma_deg"]) * DEG,
                      rng.uniform(b["min_heading_deg"], b["max_heading_deg"]) * DEG])
        if env.margin(s) > 0.02:
            starts.append(s)
    assert len(starts) == 6, f"only {len(starts)} of 20,000 draws inside with margin 0.02"
    t = problem.touchdown
    for s in starts:
        td, _worst, end = fly_point_mass(policy, problem, s)
        assert td is not None and end == "", (s, end)
        h, x, y, v, gamma, psi = td
        assert -v * math.sin(gamma) <= t.max_sink_fps and t.min_speed_fps <= v <= t.max_speed_fps, (s, td)
        assert abs(x) <= t.x_half_ft and abs(y) <= t.y_half_ft and abs(psi) <= t.psi_half_rad, (s, td)
