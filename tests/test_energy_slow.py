"""The energy-aware slow problem (testbed.energy_slow, envelope key slow_speed_axis) on a
small grid: its touchdown target holds the speed band, it is neither empty nor
everything, and the value realises itself in its own model (benchmarks/
energy_model_check.py's flight)."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from testbed import envelope, scenario
from testbed.units import FPS_PER_KT

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from energy_model_check import fly_model  # noqa: E402

from conftest import COARSE_SCENARIO  # noqa: E402

# the coarse test grid (about 75 s single-threaded): smaller slow grids leave it empty
SMALL = COARSE_SCENARIO.replace("[envelope]\n", "[envelope]\nslow_speed_axis = true\n")


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    folder = tmp_path_factory.mktemp("energy")
    path = folder / "small.toml"
    path.write_text(SMALL)
    problem = envelope.Problem.from_scenario(scenario.load(path))
    env, _file, _loaded = envelope.compute_or_load(problem, folder / "cache", progress=lambda _m: None)
    return problem, env


def _state(h, x, v_kt, gamma_deg):
    return np.array([h, x, 0.0, v_kt * FPS_PER_KT, math.radians(gamma_deg), 0.0])


def test_the_runway_level_holds_the_touchdown_speed_band(small):
    problem, env = small
    levels = np.array(env.slow.metadata["levels_ft"])
    ground = env.slow.values[int(np.flatnonzero(np.isclose(levels, 0.0))[0])]
    v_nodes = env.slow.grid.coordinate_vectors[4]
    inside_speeds = v_nodes[(ground <= 0.0).any(axis=(0, 1, 2))]
    t = problem.touchdown
    assert inside_speeds.size and inside_speeds.min() >= t.min_speed_fps - 1e-6
    assert inside_speeds.max() <= t.max_speed_fps + 1e-6


def test_the_envelope_is_neither_empty_nor_everything(small):
    _problem, env = small
    share = float(np.mean(env.slow.values[3:] <= 0.0))
    assert 1e-4 < share < 0.5, share


def test_the_value_lands_in_its_own_model_from_inside(small):
    """From inside states, the march's own model flown with the plan read at every level
    against the plan's worst wind corner lands within every limit."""
    problem, env = small
    args = envelope.energy_read_args(env)
    t = problem.touchdown
    rng = np.random.default_rng(5)
    starts = rng.uniform([800.0, -10000.0, -300.0, 190 * FPS_PER_KT, math.radians(-12.0), -0.09],
                         [1800.0, -4000.0, 300.0, 230 * FPS_PER_KT, math.radians(-6.0), 0.09], (3000, 6))
    inside = starts[env.margin(starts) > 0.02][:15]
    assert len(inside) >= 5, len(inside)
    for s in inside:
        td, _margins = fly_model(s, args)
        assert td is not None, s
        x, y, v, sink, psi = td
        assert abs(x) <= t.x_half_ft and abs(y) <= t.y_half_ft and abs(psi) <= t.psi_half_rad, (s, td)
        assert t.min_speed_fps <= v <= t.max_speed_fps and sink <= t.max_sink_fps, (s, td)
    