"""The rerun recording: entities, row counts and values read back from the .rrd, several
runs in one file, the appendable campaign log, its interrupted file, and the vehicle
attitude against the simulator's own rotation. Synthetic flights, no viewer, no JSBSim."""

import math
import types
from collections import defaultdict

import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from testbed.record import FlightRecord, decimated_rows, sim_time_ns
from testbed.rerunlog import SERIES, RerunCampaignLog, pitch_quaternion, to_view, wind_axes_quaternion, write_rerun
from testbed.sim import dcm_body_from_ned


def descent(run_index, n, record=None):
    """A straight descent at 400 ft/s and -8 deg to h = 0 at 30 Hz, no envelope for the
    first 5 rows, the safety controller intervening on rows 40..59."""
    rec = FlightRecord({"scenario": "straight-in", "run_index": run_index}) if record is None else record
    gamma, dt = math.radians(-8.0), 1.0 / 30.0
    rec.event(0.0, "start")
    for i in range(n):
        left = (n - 1 - i) * dt * 400.0
        rec.append(i * dt, (left * math.sin(-gamma), -left * math.cos(gamma), 5.0, 400.0, gamma, 0.0),
                   0.1, 0.0, 0.1, 0.0, (-10.0, 4.0), math.nan if i < 5 else 0.3, i >= 5, 40 <= i < 60)
    rec.event((n - 1) * dt, "touchdown", sink_rate_fps=9.2)
    return rec


def load(path):
    """({entity: rows on sim_time}, {entity: {component: values}}, static entities, number
    of blueprints) read back from an .rrd."""
    reader = RrdReader(path)
    rows, columns, static = defaultdict(int), defaultdict(lambda: defaultdict(list)), set()
    for chunk in reader.stream():
        if chunk.is_static:
            static.add(chunk.entity_path)
        else:
            rows[chunk.entity_path] += chunk.num_rows
        batch = chunk.to_record_batch()
        for name, column in zip(batch.schema.names, batch.columns):
            if pa.types.is_duration(column.type):  # sim_time, as integer ns
                column = column.cast(pa.int64())
            columns[chunk.entity_path][name].extend(column.to_pylist())
    return rows, columns, static, len(reader.blueprints())


def test_two_runs_in_one_recording_with_world_geometry(tmp_path):
    runs = [descent(0, 120).finish(), descent(7, 90).finish()]
    slice_hxy = np.array([[0.0, -100.0, -100.0], [500.0, -3000.0, 200.0], [1000.0, -6000.0, 400.0]])
    path = tmp_path / "campaign.rrd"
    write_rerun(path, runs, runway_box_ft=100.0, envelope_slice=slice_hxy)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["campaign.rrd"]
    rows, columns, static, blueprints = load(path)

    assert blueprints == 1
    assert {"/", "/world/runway", "/world/touchdown_box", "/world/envelope_slice"} <= static
    np.testing.assert_allclose(columns["/world/envelope_slice"]["Points3D:positions"][0],
                               [[-100.0, 100.0, 0.0], [-3000.0, -200.0, 500.0], [-6000.0, -400.0, 1000.0]])
    assert columns["/world/touchdown_box"]["Boxes3D:half_sizes"][0][0][:2] == [100.0, 100.0]
    for k, rec in zip((0, 7), runs):
        n = len(rec)
        assert {f"/runs/{k}/trajectory", f"/runs/{k}/vehicle/body", f"/runs/{k}/metadata"} <= static
        expected = {name: n for name in SERIES} | {"margin": n - 5, "vehicle": n, "events": 2}
        assert {name: rows[f"/runs/{k}/{name}"] for name in expected} == expected
        h = columns[f"/runs/{k}/h_ft"]
        order = np.argsort(h["sim_time"])
        np.testing.assert_array_equal(np.array(h["sim_time"])[order], sim_time_ns(rec.t))
        np.testing.assert_allclose(np.concatenate(h["Scalars:scalars"])[order], rec.state[:, 0])
        assert np.concatenate(columns[f"/runs/{k}/intervening"]["Scalars:scalars"]).sum() == 20
        strips = columns[f"/runs/{k}/trajectory"]["LineStrips3D:strips"][0]
        assert [len(s) for s in strips] == [40, 21, n - 59]  # split where the controller takes over and lets go
        np.testing.assert_allclose(strips[0][0], to_view(*rec.state[0, :3]).ravel())
        events = [text for (text,) in columns[f"/runs/{k}/events"]["TextLog:text"]]
        assert events[0] == f"run {k} start {{}}" and "touchdown" in events[-1]


def test_campaign_log_takes_runs_one_at_a_time_and_an_interrupted_campaign_keeps_them(tmp_path):
    path = tmp_path / "campaign.rrd"
    strips_hxy = [np.zeros((2, 3)), np.ones((3, 3))]
    with pytest.raises(KeyboardInterrupt):
        with RerunCampaignLog(path, envelope_slice=strips_hxy) as log:
            log.add(descent(2, 60).finish())
            log.add(descent(3, 30))  # a live record works too
            with pytest.raises(ValueError, match="run_index 3"):
                log.add(descent(3, 10).finish())
            raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == ["campaign.interrupted.rrd"]
    rows, columns, static, _b = load(tmp_path / "campaign.interrupted.rrd")
    assert rows["/runs/2/h_ft"] == 60 and rows["/runs/3/h_ft"] == 30 and "/world/runway" in static
    assert [len(s) for s in columns["/world/envelope_slice"]["LineStrips3D:strips"][0]] == [2, 3]
    assert columns["/campaign/interrupted"]["TextDocument:text"] == [["KeyboardInterrupt"]]
    assert rr.get_global_data_recording() is None  # nothing leaked into rerun's global state


def test_vehicle_attitude_is_the_wind_axes_of_the_simulator_in_the_view_frame():
    rng = np.random.default_rng(5)
    psi, gamma, bank = rng.uniform(-math.pi, math.pi, 20), rng.uniform(-0.5, 0.5, 20), rng.uniform(-1.0, 1.0, 20)
    flip = np.diag([1.0, -1.0, -1.0])  # NED -> (x, -y, h) with the runway heading north; FRD -> FLU
    for q, p, g, b in zip(wind_axes_quaternion(psi, gamma, bank), psi, gamma, bank):
        np.testing.assert_allclose(_matrix(q), flip @ dcm_body_from_ned(0.0, 0.0, b, g, p).T @ flip, atol=1e-12)
    # the body box: the wind axes pitched by alpha (its own transform under the vehicle's)
    alpha = rng.uniform(-0.1, 0.4, 20)
    for qw, qp, p, g, b, a in zip(wind_axes_quaternion(psi, gamma, bank), pitch_quaternion(alpha), psi, gamma, bank,
                                  alpha):
        np.testing.assert_allclose(_matrix(qw) @ _matrix(qp), flip @ dcm_body_from_ned(a, 0.0, b, g, p).T @ flip,
                                   atol=1e-12)
    # A right bank lifts the left wing; a point to the right of the runway is at negative Y.
    left_wing = wind_axes_quaternion([0.0], [0.0], [0.5])[0]
    assert 2 * (left_wing[1] * left_wing[2] + left_wing[0] * left_wing[3]) > 0
    np.testing.assert_array_equal(to_view([10.0], [1.0], [2.0]), [[1.0, -2.0, 10.0]])


def _matrix(q):
    """The rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_rows_are_decimated_as_the_mcap_log_with_the_final_sample_kept(tmp_path):
    """[logging] every_steps decimates the recording's time series, pose and trajectory as
    it does the MCAP log: rows 0, every, 2 every, ... and the last (the touchdown's state)."""
    rec = descent(4, 101).finish()
    write_rerun(tmp_path / "run.rrd", [rec], every=3)
    rows, columns, _static, _b = load(tmp_path / "run.rrd")
    kept = decimated_rows(101, 3)
    assert kept[-1] == 100 and len(kept) == 35  # 0, 3, ..., 99 and 100
    assert rows["/runs/4/h_ft"] == rows["/runs/4/vehicle"] == rows["/runs/4/vehicle/body"] == len(kept)
    h = columns["/runs/4/h_ft"]
    assert sorted(h["sim_time"]) == sim_time_ns(rec.t[kept]).tolist()
    assert sum(len(strip) for strip in columns["/runs/4/trajectory"]["LineStrips3D:strips"][0]) == len(kept) + 2
    assert rows["/runs/4/events"] == 2  # events are not decimated
    assert decimated_rows(0, 3).tolist() == [] and decimated_rows(7, 3).tolist() == [0, 3, 6]


def test_view_opens_a_recording_or_every_recording_of_a_campaign_folder(tmp_path, monkeypatch, capsys):
    """`glideback view FILE` and `glideback view DIR` start the bundled viewer on the file,
    or on the folder's .rrd files together; a missing one is an error without a traceback."""
    import subprocess
    import sys

    from testbed.cli import main

    started = []
    monkeypatch.setattr(subprocess, "Popen", lambda argv: started.append(argv) or types.SimpleNamespace(wait=lambda: 0))
    for name in ("campaign.rrd", "campaign-2.rrd"):
        write_rerun(tmp_path / name, [descent(0, 10).finish()])
    assert main(["view", str(tmp_path / "campaign.rrd")]) == 0
    assert main(["view", str(tmp_path)]) == 0
    assert started == [[sys.executable, "-m", "rerun_cli", str(tmp_path / "campaign.rrd")],
                       [sys.executable, "-m", "rerun_cli", str(tmp_path / "campaign-2.rrd"),
                        str(tmp_path / "campaign.rrd")]]
    assert main(["view", str(tmp_path / "nope.rrd")]) == 2 and "no such recording" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["view", str(tmp_path / "empty")]) == 2 and "holds no rerun recording" in capsys.readouterr().err
