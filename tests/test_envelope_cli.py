"""`glideback envelope`: the written envelope, its figures, the cache, the convergence
study, and the physical-volume weighting behind it (tiny grids, a 1,000 ft ceiling)."""

import contextlib
import dataclasses
import io

import numpy as np
import pytest

import reach
from testbed import convergence, envelope, envelope_cli, scenario
from testbed.cli import main
from testbed.stretch import to_grid, to_physical

SCENARIO = """name = "tiny"
[flight_domain]
max_altitude_ft = 1000.0
min_x_ft = -6000.0
max_x_ft = 2000.0
max_abs_y_ft = 2000.0
[envelope]
slow_speed_axis = false
fast_grid = [10, 10, 10]
slow_grid = [8, 10, 8, 8]
max_horizon_s = 60.0
"""
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _run(argv):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main(argv)
    return status, out.getvalue()


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("envelope_cli")
    path = root / "tiny.toml"
    path.write_text(SCENARIO)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GLIDEBACK_CACHE", str(root / "cache"))
        status, text = _run(["envelope", str(path), "--out", str(root / "out")])
        yield dict(root=root, scenario=path, out=root / "out", status=status, text=text, mp=mp)


def test_writes_the_envelope_it_computed(first_run):
    assert first_run["status"] == 0, first_run["text"]
    written = envelope.load(first_run["out"] / "envelope.npz")
    problem = envelope.Problem.from_scenario(scenario.load(first_run["scenario"]))
    assert written.meta["key"] == problem.key()
    fresh = envelope.compute(problem, progress=lambda message: None)
    rng = np.random.default_rng(4)
    d = problem.domain
    states = np.column_stack([rng.uniform(0, d.max_altitude_ft, 500), rng.uniform(d.min_x_ft, d.max_x_ft, 500),
                              rng.uniform(-d.max_abs_y_ft, d.max_abs_y_ft, 500),
                              rng.uniform(d.min_speed_fps, d.max_speed_fps, 500),
                              rng.uniform(-0.5, 0.2, 500), rng.uniform(-np.pi, np.pi, 500)])
    margins = written.margin(states)
    np.testing.assert_allclose(margins, fresh.margin(states), atol=1e-6)
    # NaN where a state's own flight path reads off the slow grid (testbed.queries): few
    finite = np.isfinite(margins)
    assert finite.mean() > 0.95 and np.ptp(margins[finite]) > 0.1, finite.mean()
    np.testing.assert_allclose(written.slow.values, fresh.slow.values, atol=1e-6)


def test_figures_are_png_files(first_run):
    import matplotlib.image

    for name in ("fast_safe_set.png", "slow_safe_set_calm.png", "slow_safe_set_wind.png"):
        path = first_run["out"] / name
        assert path.read_bytes()[:8] == PNG_MAGIC, name
        image = matplotlib.image.imread(path)
        assert image.ndim == 3 and min(image.shape[:2]) > 200
        assert image[..., :3].std() > 0.05, f"{name} is blank"


def test_second_run_loads_from_the_cache(first_run):
    assert "fast problem (h, V, gamma)" in first_run["text"]
    before = (first_run["out"] / "envelope.npz").read_bytes()
    status, text = _run(["envelope", str(first_run["scenario"]), "--out", str(first_run["out"]), "--no-figures"])
    assert status == 0
    assert "loaded from the cache" in text
    assert "fast problem (h, V, gamma)" not in text and "slow problem" not in text
    assert (first_run["out"] / "envelope.npz").read_bytes() == before


def test_convergence_table(first_run):
    out = first_run["root"] / "conv"
    status, text = _run(["envelope", str(first_run["scenario"]), "--out", str(out), "--no-figures",
                         "--convergence", "--fast-sizes", "8,10", "--slow-sizes", "8,9x8x9x10"])
    assert status == 0, text
    rows = [line.split("|")[1:-1] for line in (out / "convergence.md").read_text().splitlines()
            if line.startswith(("| fast", "| slow"))]
    assert [(r[0].strip(), r[1].strip(), r[2].strip()) for r in rows] == [
        ("fast", "8", "8 x 8 x 8"), ("fast", "10", "10 x 10 x 10"), ("slow", "8", "8 x 8 x 8 x 8"), ("slow", "", "9 x 8 x 9 x 10")]
    volumes = [float(r[3]) for r in rows]
    assert all(0.0 <= v <= 1.0 for v in volumes)
    assert float(rows[1][4]) == pytest.approx(volumes[1] - volumes[0], abs=2e-4)
    # the fast problem at 10 points is the scenario's own fast problem: the same volume
    problem = envelope.Problem.from_scenario(scenario.load(first_run["scenario"]))
    main_env = envelope.load(first_run["out"] / "envelope.npz")
    assert volumes[1] == pytest.approx(convergence.safe_volume(problem, main_env.fast, convergence.FAST_AXES), abs=1e-4)


def test_sixd_comparison_sorts_every_node(first_run):
    """A hand-made 6D value that agrees with the decomposition except on one psi layer,
    where it says the opposite: those nodes, and only those, count as disagreements."""
    base = envelope.load(first_run["out"] / "envelope.npz")
    problem = envelope.Problem.from_scenario(scenario.load(first_run["scenario"]))
    problem = dataclasses.replace(problem, spec=dict(problem.spec, sixd_grid=[6, 8, 8, 6, 6, 6],
                                                     sixd_max_altitude_ft=800.0))
    grid = envelope.sixd_grid(problem)
    nodes = envelope.physical_mesh(grid, envelope.stretches(problem, envelope_cli.SIXD_AXES, True))
    margin = base.margin(np.stack(np.broadcast_arrays(*nodes), axis=-1).reshape(-1, 6)).reshape(grid.shape)
    flip = np.zeros(grid.shape, bool)
    flip[..., 2] = True
    decomposition = margin >= 0
    values = np.where(decomposition ^ flip, -1.0, 1.0).astype(np.float32)
    env = envelope.Envelope(base.fast, base.slow, reach.ValueFunction(grid, values, {"set": "V <= 0"}), base.meta)
    categories, _nodes = envelope_cli.compare_sixd(env, problem)
    d = problem.domain
    h, x, y, v, g, _p = np.broadcast_arrays(*nodes)
    compared = ((h >= 0) & (h <= 800.0) & (x >= d.min_x_ft) & (x <= d.max_x_ft) & (np.abs(y) <= d.max_abs_y_ft)
                & (v >= d.min_speed_fps) & (v <= d.max_speed_fps) & (g >= d.min_gamma_rad) & (g <= d.max_gamma_rad)
                & np.isfinite(margin))
    assert 0 < compared.sum() < compared.size
    assert ((categories != 0) == compared).all()
    for code, expected in ((1, decomposition & ~flip), (2, ~decomposition & ~flip), (3, ~decomposition & flip),
                           (4, decomposition & flip)):
        assert ((categories == code) == (compared & expected)).all(), code
    assert (categories[compared & flip] >= 3).all() and (categories[compared & ~flip] <= 2).all()


@pytest.mark.parametrize("option, text", [("--fast-sizes", "30,x"), ("--fast-sizes", "30x30"),
                                          ("--slow-sizes", "20x20x20"), ("--slow-sizes", "31x51x37x7")])
def test_bad_sizes_are_reported(first_run, capsys, option, text):
    assert main(["envelope", str(first_run["scenario"]), "--out", str(first_run["root"] / "bad"),
                 "--convergence", option, text]) == 2
    err = capsys.readouterr().err
    assert option in err and repr(text) in err and "at least 8" in err


def _stretched_h_grid(scale_ft, ceiling_ft, n):
    """A 2-D grid uniform in to_grid(h, scale) padded two cells past [0, ceiling], with a
    periodic second axis, as the envelope builds them."""
    top = to_grid(ceiling_ft, scale_ft)
    step = top / (n - 5)
    return reach.Grid([-2 * step, -np.pi], [top + 2 * step, np.pi], (n, 12), periodic=(1,))


@pytest.mark.parametrize("scale_ft", [0.0, 300.0])
def test_volume_weighting_is_exact_for_a_half_space_on_a_cell_boundary(scale_ft):
    ceiling, n = 4000.0, 25
    grid = _stretched_h_grid(scale_ft, ceiling, n)
    xi = grid.coordinate_vectors[0]
    cut = to_physical(xi[9] + 0.5 * grid.spacing[0], scale_ft)  # h <= cut holds at nodes 0..9 exactly
    inside = np.broadcast_to((to_physical(xi, scale_ft) <= cut)[:, None], grid.shape)
    share = convergence.volume_fraction(inside, grid, [(scale_ft, 0.0), (0.0, 0.0)], [(0.0, ceiling), None])
    assert share == pytest.approx(cut / ceiling, rel=1e-12)
    if scale_ft:
        assert abs(inside.mean() - cut / ceiling) > 0.2  # a node count would be far off


def test_volume_weighting_converges_for_a_half_space_off_the_nodes():
    ceiling, cut = 4000.0, 1234.5
    for n in (20, 40, 80):
        grid = _stretched_h_grid(500.0, ceiling, n)
        h = to_physical(grid.coordinate_vectors[0], 500.0)
        inside = np.broadcast_to((h <= cut)[:, None], grid.shape)
        share = convergence.volume_fraction(inside, grid, [(500.0, 0.0), (0.0, 0.0)], [(0.0, ceiling), None])
        cell = np.diff(to_physical(grid.coordinate_vectors[0], 500.0)).max()
        assert abs(share - cut / ceiling) <= cell / ceiling  # off by at most the cell holding the cut


def test_axis_weights_partition_the_domain():
    xi = np.linspace(-2.0, 12.0, 15)
    w = convergence.axis_weights(xi, 1.0, 3.0, 1.0, lo=to_physical(0.0, 3.0, 1.0), hi=to_physical(10.0, 3.0, 1.0))
    assert w.sum() == pytest.approx(to_physical(10.0, 3.0, 1.0) - to_physical(0.0, 3.0, 1.0), rel=1e-12)
    assert (w[:2] == 0).all() and (w[-2:] == 0).all() and (w >= 0).all()
