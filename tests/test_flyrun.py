"""Run K of a scenario flown closed loop in JSBSim: landings with and without the safety
controller, outside starts, the MCAP and rerun logs, reproducibility and bad inputs.

The envelope is the session's coarse one (conftest `coarse`: low ceiling, small grids,
shared with the envelope tests); every scenario below copies its [flight_domain] and
[envelope] and differs only in keys the envelope does not depend on, so they all load it
from the coarse fixture's cache. Starts are drawn around the glide path, where that
envelope's slow set is: a wedge along x of about -7 h with small |y| and |psi|."""

import json
import tomllib

import numpy as np
import pytest
from mcap.reader import make_reader
from rerun.chunk import RrdReader

from testbed import envelope as envelope_module
from testbed import scenario as scenario_module
from testbed.cli import main
from testbed.errors import InputError
from testbed.flyrun import RUN_COLUMNS, envelope_slice, fly_run
from testbed.initial import initial_state
from testbed.record import decimated_rows

from conftest import assert_every_inside_run_landed


def _toml(sections):
    lines = []
    for section, keys in sections.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in keys.items()]
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def make(tmp_path_factory, coarse):
    """make(name, **sections) -> (Scenario, Envelope, envelope path): a scenario with the
    coarse scenario's envelope keys and initial box (around the glide path) and the given
    sections' keys, its envelope loaded from the coarse fixture's cache."""
    root = tmp_path_factory.mktemp("flyrun")
    coarse_path, _scn, _problem, _env, coarse_env_path = coarse
    raw = tomllib.loads(coarse_path.read_text())
    envelope_keys = {section: raw[section] for section in ("flight_domain", "envelope")}

    def build(name, **sections):
        initial = {"distribution": "inside", "margin": 0.05, **raw["initial"], **sections.pop("initial", {})}
        path = root / f"{name}.toml"
        path.write_text(f'name = "{name}"\n' + _toml({**envelope_keys, "initial": initial,
                                                       "campaign": {"runs": 50, "seed": 11}, **sections}))
        scn = scenario_module.load(path)
        env, env_path, loaded = envelope_module.compute_or_load(envelope_module.Problem.from_scenario(scn),
                                                                coarse_env_path.parent, progress=lambda m: None)
        assert loaded and env_path == coarse_env_path  # the envelope keys are the coarse scenario's
        return scn, env, env_path
    return build


def _runs(make, name, runs, **sections):
    scn, env, path = make(name, **sections)
    return [fly_run(scn, k, None, env, path, log_mcap=False) for k in runs]


FINAL = {"distribution": "box", "min_altitude_ft": 900.0, "max_altitude_ft": 1000.0,
         "min_x_ft": -7000.0, "max_x_ft": -6500.0, "min_y_ft": -300.0, "max_y_ft": 300.0,
         "min_speed_kt": 200.0, "max_speed_kt": 230.0, "min_gamma_deg": -9.0, "max_gamma_deg": -8.0,
         "min_heading_deg": -5.0, "max_heading_deg": 5.0}  # a straight-in final approach


def test_approach_alone_lands_from_nominal_conditions_in_calm_air(make):
    rows = _runs(make, "approach", range(3), guidance={"nominal": "approach"}, controller={"enabled": False},
                 wind_sampling={"mode": "calm"}, initial=FINAL)
    for row in rows:
        assert set(row) == set(RUN_COLUMNS)
        assert row["outcome"] == "landed" and row["landed"] == 1, row
        assert row["interventions"] == 0 and row["wind_max_fps"] < 1e-6  # calm: JSBSim's total wind is round-off


PILOT_RUNS = range(6)


@pytest.fixture(scope="module")
def pilot_rows(make):
    """Rows of the same seeded inside starts flown by the careless pilot, controller on and
    off, under sampled winds inside the bound and under the worst-case wind."""
    out = {}
    for wind in ("sampled", "worst-case"):
        for on in (True, False):
            out[wind, on] = _runs(make, f"pilot-{wind}-{on}", PILOT_RUNS, guidance={"nominal": "pilot"},
                                  controller={"enabled": on}, wind_sampling={"mode": wind, "clip_to_bound": True},
                                  initial={"margin": 0.01})
    return out


@pytest.mark.xfail(strict=True, reason=(
    "measured with the controller's lead ([controller] lead_s = 0.6): 1 of 6 runs land with sampled wind, 0 of 6 "
    "under the worst-case wind (1 before the lead carried the attitude's motion through the inner loop, stop 23; 1 "
    "and 0 without the lead), most over the sink limit; the 200-run careless-pilot "
    "campaign (careless-pilot-v-free.toml) lands 33 (16.5 %, Wilson 12.0 to 22.3 %; 35 at stop 22, 33 before the lead flew the present command below the "
    "runway, 18 without the lead), and the energy-aware envelope with "
    "the controller flying from the start 143 of 200 (README, 'What the envelope does not yet do')"))
@pytest.mark.parametrize("wind", ["sampled", "worst-case"])
def test_pilot_inside_the_envelope_with_the_controller_lands(pilot_rows, wind):
    rows = pilot_rows[wind, True]
    assert_every_inside_run_landed(rows, 0.01)
    assert any(r["interventions"] > 0 for r in rows)  # the pilot alone would not have
    assert all(r["min_margin"] > 0.0 for r in rows)   # never left the envelope


OFF_TIE = pytest.mark.xfail(strict=True, reason=(
    "measured on these 6 starts of the V-free envelope: under the worst-case wind the controller on lands 0 since "
    "the lead carries the attitude's motion through the inner loop (stop 23; 1 before), as many as off; at campaign "
    "scale on the energy-aware envelope careless-pilot.toml lands 198 of 200 with the controller and 0 without it (README)"))


@pytest.mark.parametrize("wind", ["sampled", pytest.param("worst-case", marks=OFF_TIE)])
def test_controller_off_fails_more_often(pilot_rows, wind):
    """Measured on these 6 starts: the controller on lands 1 under sampled winds, off 0 (a
    tie at 0 before the lead flew the present command in its last 0.6 s, where its
    prediction is below the runway); at campaign scale careless-pilot.toml's runs with
    the controller against their twins without it (README)."""
    on = sum(r["landed"] for r in pilot_rows[wind, True])
    off = sum(r["landed"] for r in pilot_rows[wind, False])
    assert off < on, (wind, on, off)


def test_controller_on_and_off_fly_the_same_starts(pilot_rows):
    """The draws depend on (seed, K) only, not on the controller, so on and off compare like with like."""
    for wind in ("sampled", "worst-case"):
        for column in ("h0_ft", "x0_ft", "y0_ft", "v0_fps", "gamma0_rad", "psi0_rad"):
            assert [r[column] for r in pilot_rows[wind, True]] == [r[column] for r in pilot_rows[wind, False]]


@pytest.mark.parametrize("wind", ["sampled", "worst-case"])
def test_a_run_flown_without_the_controller_is_the_scenario_with_it_off(make, pilot_rows, wind):
    """fly_run(..., table=WITHOUT_CONTROLLER) of the controller-on scenario ([controller]
    compare_without's second flight) gives the rows of the same scenario with enabled =
    false, the worst-case wind included (chosen by a controller that does not fly)."""
    from testbed.store import TIMING_COLUMNS, WITHOUT_CONTROLLER
    scn, env, path = make(f"pilot-{wind}-True", guidance={"nominal": "pilot"}, controller={"enabled": True},
                          wind_sampling={"mode": wind, "clip_to_bound": True}, initial={"margin": 0.01})
    twins = [fly_run(scn, k, None, env, path, log_mcap=False, table=WITHOUT_CONTROLLER) for k in PILOT_RUNS]

    def flight(rows):
        return [{c: v for c, v in r.items() if c not in TIMING_COLUMNS} for r in rows]
    assert flight(twins) == flight(pilot_rows[wind, False])
    assert flight(twins) != flight(pilot_rows[wind, True])  # and not the flights with it on


def test_outside_starts_under_the_worst_case_wind_mostly_fail(make):
    """From starts clearly outside (margin <= -0.05), under the worst-case wind, with the
    approach guidance and the controller on, at most a third land (measured: 2 of 6)."""
    rows = _runs(make, "outside", range(6), guidance={"nominal": "approach"}, controller={"enabled": True},
                 wind_sampling={"mode": "worst-case"}, initial={"distribution": "outside", "margin": 0.05})
    assert all(r["grp"] == "outside" and r["margin0"] <= -0.05 for r in rows)
    assert sum(r["landed"] for r in rows) <= len(rows) // 3, [(r["outcome"], r["reason"]) for r in rows]


def _read_mcap(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = [(channel.topic, message.log_time, json.loads(message.data))
                    for _schema, channel, message in reader.iter_messages(log_time_order=False)]
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return summary, messages, metadata


def test_fly_command_flies_a_run_without_the_controller(make, tmp_path, monkeypatch, capsys):
    """`glideback fly --without-controller`: run K with the controller off, into
    runs/<name>-fly/run-K-without-controller by default, its log saying so; refused (exit
    2, naming the flag and the key) where the scenario's controller is off already."""
    on, env, env_path = make("twin", guidance={"nominal": "approach"}, controller={"enabled": True},
                             wind_sampling={"mode": "mean"}, initial=FINAL)
    off = make("twin-off", guidance={"nominal": "approach"}, controller={"enabled": False},
               wind_sampling={"mode": "mean"}, initial=FINAL)[0]
    monkeypatch.setenv("GLIDEBACK_CACHE", str(env_path.parent))
    monkeypatch.chdir(tmp_path)
    code = main(["fly", str(on.source), "--run", "1", "--without-controller"])
    printed = capsys.readouterr().out
    out = tmp_path / "runs" / "twin-fly" / "run-1-without-controller"
    assert sorted(p.name for p in out.iterdir()) == ["run.mcap", "run.rrd"] and "controller off" in printed
    _summary, _messages, metadata = _read_mcap(out / "run.mcap")
    assert metadata["glideback"]["controller"] == "false" and metadata["glideback"]["table"] == "runs_without_controller"
    assert code in (0, 1) and "0 interventions" in printed
    assert main(["fly", str(off.source), "--run", "1", "--without-controller"]) == 2
    err = capsys.readouterr().err
    assert "--without-controller" in err and "[controller] enabled = false" in err
    assert not (tmp_path / "runs" / "twin-off-fly").exists()


def test_fly_command_writes_mcap_and_rerun_that_read_back(make, tmp_path, monkeypatch, capsys):
    scn, env, env_path = make("logged", guidance={"nominal": "approach"}, controller={"enabled": False},
                              wind_sampling={"mode": "mean"}, logging={"every_steps": 2}, initial=FINAL)
    monkeypatch.setenv("GLIDEBACK_CACHE", str(env_path.parent))
    out = tmp_path / "run"
    code = main(["fly", str(scn.source), "--run", "2", "--out", str(out)])
    printed = capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == ["run.mcap", "run.rrd"]
    row, data = fly_run(scn, 2, None, env, env_path, log_mcap=False, log_rerun_record=True)
    assert code == (0 if row["landed"] else 1)
    assert row["td_t_s"] is not None  # a touchdown, landed or not: its figures are printed
    for name in ("sink rate", "speed", "heading", "first contact", "outcome", "interventions", "min margin"):
        assert name in printed

    summary, messages, metadata = _read_mcap(out / "run.mcap")
    channels = {c.topic: c for c in summary.channels.values()}
    assert set(channels) == {"/state", "/command", "/wind", "/envelope", "/events"}
    for ch in channels.values():
        assert ch.message_encoding == "json" and summary.schemas[ch.schema_id].encoding == "jsonschema"
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    counts = summary.statistics.channel_message_counts
    # one row per guidance step and the final sample, decimated to every second, the last kept
    rows_logged = counts[channels["/state"].id]
    assert rows_logged == len(decimated_rows(len(data), 2))
    assert counts[channels["/command"].id] == counts[channels["/wind"].id] == counts[channels["/envelope"].id] == rows_logged
    events = [m[2] for m in messages if m[0] == "/events"]
    assert events[0]["kind"] == "start"
    touchdown = [e for e in events if e["kind"] == "touchdown"]
    assert len(touchdown) == 1 and touchdown[0]["detail"]["landed"] is bool(row["landed"])
    assert touchdown[0]["detail"]["sink_rate_fps"] == pytest.approx(row["td_sink_fps"])
    assert events[-1]["kind"] == ("touchdown" if row["landed"] else "failure")
    assert [m for m in messages if m[0] == "/state"][-1][2]["t"] == pytest.approx(data.t[-1])  # the final sample
    starts = sum(e["kind"] == "intervention_start" for e in events)
    assert starts == row["interventions"] == sum(e["kind"] == "intervention_end" for e in events)
    state = [m for m in messages if m[0] == "/state"]
    assert state[0][2]["h_ft"] == pytest.approx(row["h0_ft"]) and state[0][1] == 0
    assert all(m[1] == round(m[2]["t"] * 1e9) for m in state)
    meta = metadata["glideback"]
    assert meta["scenario"] == "logged" and json.loads(meta["run_index"]) == 2 and json.loads(meta["seed"]) == 11
    assert len(meta["vehicle_sha256"]) == 64 and len(meta["scenario_sha256"]) == 64 and "glideback" in meta["code_version"]

    reader = RrdReader(out / "run.rrd")
    entities = {chunk.entity_path for chunk in reader.stream()}
    assert {"/world/runway", "/world/touchdown_box", "/world/envelope_slice", "/runs/2/trajectory", "/runs/2/h_ft",
            "/runs/2/margin", "/runs/2/vehicle"} <= entities


def test_envelope_slice_points_lie_on_the_boundary(make):
    _scn, env, _path = make("slice")
    points = envelope_slice(env)
    assert points.ndim == 2 and points.shape[1] == 3 and len(points) > 10
    assert np.all(points[:, 0] >= 0.0) and np.all(points[:, 2] == 0.0)
    grid_points = env.grid_state(np.column_stack([points, np.zeros((len(points), 3))]))[:, [0, 1, 2, 5]]
    sign = 1.0 if env.slow.metadata["set"] == "V >= 0" else -1.0
    values = sign * env.slow.value(grid_points)
    assert np.max(np.abs(values)) < 0.05 * np.ptp(sign * env.slow.values)


def test_run_k_is_reproducible_and_its_draws_depend_on_seed_and_k_only(make):
    scn, env, path = make("repeat", guidance={"nominal": "pilot"}, wind_sampling={"mode": "sampled", "turbulence": "light"},
                          initial={"distribution": "box"})
    a, b = (fly_run(scn, 4, None, env, path, log_mcap=False) for _ in range(2))
    wall = ("wall_s", "jsbsim_s")
    assert {k: v for k, v in a.items() if k not in wall} == {k: v for k, v in b.items() if k not in wall}
    assert 0.0 < a["jsbsim_s"] < a["wall_s"]
    assert fly_run(scn, 5, None, env, path, log_mcap=False)["x0_ft"] != a["x0_ft"]
    assert np.array_equal(initial_state(scn, env, 4)[0], [a[k] for k in ("h0_ft", "x0_ft", "y0_ft", "v0_fps", "gamma0_rad", "psi0_rad")])


@pytest.mark.parametrize("distribution", ["inside", "outside", "boundary"])
def test_a_start_is_the_first_accepted_draw_of_its_batch(make, distribution):
    """initial_state queries a batch's margins a few at a time and stops at the first state
    accepted: it must be the state the whole batch's margins pick (the first accepted in
    draw order), with that margin."""
    from testbed.initial import _BATCH, box, streams
    scn, env, _path = make(f"first-{distribution}", initial={"distribution": distribution, "margin": 0.05})
    lo, hi = box(scn)
    accept = {"inside": lambda m: m >= 0.05, "outside": lambda m: m <= -0.05,
              "boundary": lambda m: np.abs(m) <= scn.raw["initial"]["boundary_band"]}[distribution]
    for k in range(6):
        states = streams(scn, k)["initial"].uniform(lo, hi, size=(_BATCH, 6))
        margins = env.margin(states)
        ok = np.flatnonzero(np.isfinite(margins) & accept(margins))
        assert ok.size, (distribution, k)  # within the first batch here
        state, margin, group = initial_state(scn, env, k)
        assert np.array_equal(state, states[ok[0]]) and margin == margins[ok[0]] and group == distribution


def test_bad_inputs_are_input_errors_naming_the_key(make, tmp_path, capsys):
    scn, env, path = make("impossible", initial={"distribution": "inside", "margin": 0.99, "max_draws": 600})
    with pytest.raises(InputError, match=r"\[initial\] max_draws = 600"):
        fly_run(scn, 0, None, env, path, log_mcap=False)
    with pytest.raises(InputError, match="run index"):
        fly_run(scn, -1, None, env, path, log_mcap=False)
    scn6, env6, path6 = make("no-6d", controller={"source": "6d"})
    with pytest.raises(InputError, match=r"\[controller\] source"):
        fly_run(scn6, 0, None, env6, path6, log_mcap=False)
    assert main(["fly", str(tmp_path / "missing.toml"), "--run", "0"]) == 2
    assert main(["fly", str(scn.source), "--run", "50", "--out", str(tmp_path / "x")]) == 2
    assert "[campaign] runs" in capsys.readouterr().err
