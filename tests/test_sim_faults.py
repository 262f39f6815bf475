"""Simulation faults end a run with the right outcome and reason, a valid log, and no hang.

Real JSBSim flights reach the simulated-time limit ([sim] max_time_s) and the wall-clock
limit ([sim] max_wall_s: a long glide flown at 2000 Hz that would take several seconds of
wall time). A diverging flight model cannot be provoked honestly with the shipped vehicle,
so the state checks are tested on real samples with a NaN, an infinity or the gear below
the runway put in, and the whole loop with faults injected into RLVSim.step (a NaN state,
an exception) to show that the row, the events and the MCAP log come out whole."""

import json
import math

import numpy as np
import pytest
from mcap.reader import make_reader

from testbed import envelope, flyrun, scenario
from testbed.geodesy import Runway
from testbed.sim import RLVSim

# A long, straight glide under constant commands: about 90 s from 4,000 ft to the ground.
LONG_GLIDE = """\
name = "long-glide"
[flight_domain]
max_altitude_ft = 5000
min_x_ft = -60000
max_x_ft = 2000
max_abs_y_ft = 10000
min_speed_kt = 80
max_speed_kt = 500
[envelope]
slow_speed_axis = false
fast_grid = [9, 9, 9]
slow_grid = [9, 9, 9, 8]
scheme = "first_order"
[initial]
distribution = "box"
min_altitude_ft = 4000
max_altitude_ft = 4500
min_x_ft = -50000
max_x_ft = -48000
min_y_ft = -200
max_y_ft = 200
min_speed_kt = 200
max_speed_kt = 230
min_gamma_deg = -6
max_gamma_deg = -4
min_heading_deg = -5
max_heading_deg = 5
[controller]
enabled = false
[wind_sampling]
mode = "calm"
[campaign]
runs = 1
"""


@pytest.fixture(scope="module")
def glide(tmp_path_factory):
    """make(extra TOML) -> (Scenario, Envelope, folder): the long glide with extra sections,
    over one tiny envelope computed for this module."""
    folder = tmp_path_factory.mktemp("faults")
    cache = folder / "cache"

    def make(extra):
        path = folder / f"glide-{abs(hash(extra))}.toml"
        path.write_text(LONG_GLIDE + extra)
        scn = scenario.load(path)
        env, _path, _loaded = envelope.compute_or_load(envelope.Problem.from_scenario(scn), cache, progress=lambda _m: None)
        return scn, env, folder
    return make


HOLD = '[guidance]\nnominal = "hold"\nhold_alpha_deg = 8.0\n'


def fly(glide, extra, log=True):
    scn, env, folder = glide(extra)
    mcap = folder / f"run-{abs(hash(extra))}.mcap"
    row = flyrun.fly_run(scn, 0, folder, env, log_mcap=mcap if log else False)
    return row, mcap


def log_of(path):
    """(/state times, events) of a finished MCAP log, read with CRCs checked."""
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        messages = [(ch.topic, json.loads(m.data)) for _s, ch, m in reader.iter_messages(log_time_order=False)]
    return [m["t"] for t, m in messages if t == "/state"], [m for t, m in messages if t == "/events"]


def test_simulated_time_limit_ends_the_run_as_a_failure(glide):
    row, mcap = fly(glide, HOLD + "[sim]\nmax_time_s = 1.0\n")
    assert row["outcome"] == "failure" and row["reason"] == "time limit: 1 s simulated"
    assert 1.0 <= row["sim_s"] < 1.0 + 2.0 / 30.0 and row["landed"] == 0 and row["td_t_s"] is None
    times, events = log_of(mcap)
    assert events[-1]["kind"] == "failure" and events[-1]["detail"]["reason"] == row["reason"]
    assert times[-1] == pytest.approx(row["sim_s"])


def test_wall_clock_limit_ends_a_long_run_as_an_error(glide):
    """At 2000 Hz with guidance at 1000 Hz the glide takes several seconds of wall time;
    the limit of 1 s stops it, well before the ground, as an error with a whole log."""
    row, mcap = fly(glide, HOLD.replace("[guidance]\n", "[guidance]\nrate_hz = 1000\n")
                    + "[sim]\nrate_hz = 2000\nmax_wall_s = 1.0\n")
    assert row["outcome"] == "error" and row["reason"] == "wall-clock limit: 1 s" and row["traceback"] == ""
    assert row["wall_s"] >= 1.0 and 0.0 < row["sim_s"] < 60.0 and row["td_t_s"] is None
    times, events = log_of(mcap)
    assert events[-1]["detail"] == {"outcome": "error", "reason": row["reason"]}
    assert times[-1] == pytest.approx(row["sim_s"])


def test_the_state_checks_catch_nan_infinity_and_gear_below_ground(tmp_path):
    state0 = [1000.0, -5000.0, 0.0, 350.0, math.radians(-8.0), 0.0]
    sim = RLVSim(state0, alpha0=math.radians(6.0), runway=Runway())
    (tmp_path / "defaults.toml").write_text("")  # the default flight domain and touchdown limits
    defaults = scenario.load(tmp_path / "defaults.toml")
    domain, limits = defaults.domain, defaults.touchdown
    sample = sim.read()
    assert flyrun._ended(sim, sample, domain, limits, 900.0) is None  # a healthy sample goes on
    for bad in (math.nan, math.inf, -math.inf):
        for i in range(6):
            state = np.array(sample.state, dtype=float)
            state[i] = bad
            end = flyrun._ended(sim, sample._replace(state=state), domain, limits, 900.0)
            assert (end.outcome, end.reason) == ("error", "non-finite state"), (bad, i)
    state = np.array(sample.state, dtype=float)
    state[0] = -5.0
    end = flyrun._ended(sim, sample._replace(state=state), domain, limits, 900.0)
    assert end.outcome == "error" and end.reason == "gear 5.0 ft below the runway without a ground contact"


@pytest.mark.parametrize("fault", ["nan", "exception"])
def test_a_flight_model_failing_mid_run_is_an_error_row_with_a_whole_log(glide, monkeypatch, fault):
    """RLVSim.step returns a NaN state (or raises) from the 40th guidance step on."""
    real_step, calls = RLVSim.step, []

    def failing_step(self, n=1):
        calls.append(n)
        sample = real_step(self, n)
        if len(calls) >= 40:
            if fault == "exception":
                raise RuntimeError("injected flight-model failure")
            return sample._replace(state=np.full(6, np.nan))
        return sample

    monkeypatch.setattr(RLVSim, "step", failing_step)
    row, mcap = fly(glide, HOLD + f"# {fault}\n")
    assert len(calls) == 40 and row["outcome"] == "error" and row["landed"] == 0
    if fault == "nan":
        assert row["reason"] == "non-finite state" and row["traceback"] == ""
    else:
        assert row["reason"] == "RuntimeError" and "injected flight-model failure" in row["traceback"]
    assert math.isfinite(row["sim_s"]) and row["steps"] > 0
    times, events = log_of(mcap)
    # 40 guidance steps logged once each; the NaN sample (or none, after the exception) is not
    assert len(times) == 40 and np.all(np.diff(times) > 0.0)
    assert events[-1]["detail"] == {"outcome": "error", "reason": row["reason"]}


def test_a_structural_contact_is_a_failure_that_names_the_part():
    from types import SimpleNamespace

    from testbed.constraints import TouchdownLimits
    from testbed.sim import Touchdown

    def end(kind, part):
        td = Touchdown(t=30.0, x=0.0, y=0.0, V=300.0, gamma=-0.03, psi=0.0, sink_rate=9.0, first_contact=kind, part=part)
        return flyrun._ended(SimpleNamespace(touchdown=td), None, None, TouchdownLimits(), 400.0)

    struck = end("structure", "tail")
    assert (struck.outcome, struck.reason) == ("failure", "structural contact: tail")
    assert (end("main", "").outcome, end("main", "").reason) == ("landed", "")
