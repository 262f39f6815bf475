"""ValueFunction storage (bit-identical round trip, content hash, no pickles) and queries."""

import json
import zipfile

import numpy as np
import pytest

import reach
from reach.systems import RigidMotion2D


@pytest.fixture(scope="module")
def vf():
    g = reach.Grid([-2, -2, 0], [2, 2, 1], (21, 17, 6), periodic=(2,))
    x, y, z = g.mesh()
    values = g.broadcast(np.hypot(x, y) - 1 + 0.1 * np.sin(2 * np.pi * z)).astype(np.float32)
    meta = dict(formulation="brt", set="V <= 0", horizon=1.5, system=dict(name="test", speed=5.0), steps=3)
    return reach.ValueFunction(g, values, meta, times=np.array([-0.5, -1.5]), slices=np.stack([values, values + 1]))


def test_save_load_is_bit_identical(tmp_path, vf):
    path = tmp_path / "v.npz"
    vf.save(path)
    back = reach.ValueFunction.load(path)
    assert back.values.dtype == np.float32 and back.values.tobytes() == vf.values.tobytes()
    assert back.slices.tobytes() == vf.slices.tobytes() and np.array_equal(back.times, vf.times)
    assert back.grid == vf.grid and back.metadata == vf.metadata
    assert back.content_hash() == vf.content_hash()


def test_file_has_no_pickles_and_detects_edits(tmp_path, vf):
    path = tmp_path / "v.npz"
    vf.save(path)
    with np.load(path, allow_pickle=False) as data:  # would raise on an object array
        assert {"values", "metadata", "content_hash"} <= set(data.files)
        assert json.loads(str(data["metadata"]))["horizon"] == 1.5
    edited = dict(np.load(path, allow_pickle=False))
    edited["values"] = edited["values"].copy()
    edited["values"][3, 4, 5] += 1e-3
    np.savez(tmp_path / "edited.npz", **edited)
    with pytest.raises(ValueError, match="hash"):
        reach.ValueFunction.load(tmp_path / "edited.npz")
    with zipfile.ZipFile(path) as z:
        assert all(name.endswith(".npy") for name in z.namelist())


def test_hash_depends_on_content(vf):
    other = reach.ValueFunction(vf.grid, vf.values.copy(), dict(vf.metadata, horizon=2.0))
    same = reach.ValueFunction(vf.grid, vf.values.copy(), dict(vf.metadata), times=vf.times, slices=vf.slices.copy())
    assert same.content_hash() == vf.content_hash() and other.content_hash() != vf.content_hash()


def test_value_gradient_contains(vf):
    node = vf.grid.lo + np.array([10, 8, 2]) * vf.grid.spacing
    assert vf.value(node) == vf.values[10, 8, 2]
    pts = np.array([[0.0, 0.0, 0.25], [1.9, 0.0, 0.5], [3.0, 0.0, 0.0]])
    assert list(vf.contains(pts)) == [True, False, False]  # False off the grid
    assert vf.contains(pts[0], margin=0.5) and not vf.contains(pts[0], margin=2.0)
    p = np.array([1.05, 0.125, 0.0])
    r = np.hypot(p[0], p[1])
    assert vf.gradient(p)[:2] == pytest.approx([p[0] / r, p[1] / r], abs=0.02)  # of hypot(x, y), to O(dx)
    kernel = reach.ValueFunction(vf.grid, vf.values, dict(vf.metadata, set="V >= 0"))
    assert list(kernel.contains(pts)) == [False, True, False]


def test_solver_output_round_trips(tmp_path):
    g = reach.Grid([-2, -2], [2, 2], (41, 41))
    x, y = g.mesh()
    vf = reach.solve(RigidMotion2D(velocity=(1.0, 0.5)), g, g.broadcast(np.hypot(x, y) - 0.75), 0.3,
                     formulation="brs", dtype="float64", times=[0.1, 0.3])
    vf.save(tmp_path / "solved")
    back = reach.ValueFunction.load(tmp_path / "solved.npz")
    assert back.content_hash() == vf.content_hash() and back.values.tobytes() == vf.values.tobytes()
    for key in ("formulation", "scheme", "integrator", "cfl", "dtype", "horizon", "system", "code_version", "steps"):
        assert key in back.metadata
    assert back.metadata["system"]["velocity"] == [1.0, 0.5]
