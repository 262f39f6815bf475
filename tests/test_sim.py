"""The JSBSim RLV: frames, attitude loop, wind, touchdown and bad input, flying the real rlv.xml."""

import math

import numpy as np
import pytest

from testbed.errors import InputError
from testbed.geodesy import Runway, RunwayFrame
from testbed.sim import PROJECT_ROOT, RLVSim

KT = 1.6878098571011957  # ft/s per knot

# The inner loop's documented step response (rlv.xml, README "The vehicle").
SETTLE_2PCT_S = 2.0
OVERSHOOT_PCT = 3.0


def test_runway_frame_round_trip_and_axes():
    frame = RunwayFrame(Runway(latitude_deg=47.0, longitude_deg=8.0, elevation_ft=1400.0, heading_deg=60.0))
    for x, y, h in [(0.0, 0.0, 0.0), (-10000.0, 3000.0, 35000.0), (9000.0, -9000.0, 10.0)]:
        lat, lon, alt = frame.geodetic(x, y, h)
        xb, yb, hb = frame.position(lat, lon, alt)
        assert abs(xb - x) < 1e-6 and abs(yb - y) < 1e-6 and abs(hb - h) < 1e-9
    # 1,000 ft down the runway (heading 60 deg) is 500 ft north and 866 ft east.
    lat, lon, _ = frame.geodetic(1000.0, 0.0, 0.0)
    n = (lat - frame.lat0) * frame.r_meridian
    e = (lon - frame.lon0) * frame.r_normal * math.cos(frame.lat0)
    assert n == pytest.approx(500.0, abs=0.5) and e == pytest.approx(866.0, abs=0.5)


def test_initial_state_is_placed_exactly():
    state0 = np.array([3000.0, -12000.0, 2500.0, 230 * KT, math.radians(-9.0), math.radians(20.0)])
    sim = RLVSim(state0, alpha0=math.radians(10.0), bank0=math.radians(25.0))
    s = sim.read()
    assert np.allclose(s.state, state0, atol=1e-6)
    assert s.alpha == pytest.approx(math.radians(10.0), abs=1e-9)
    assert s.bank == pytest.approx(math.radians(25.0), abs=1e-9)
    assert abs(s.beta) < 1e-9
    # The main gear, not the CG, is at h: the CG sits about 9 ft higher.
    assert sim.fdm["position/h-agl-ft"] - s.state[0] > 8.0


def _step_metrics(t, y, y0, y1):
    err = (y - y1) / (y1 - y0)
    overshoot = max(0.0, float(np.max(err))) * 100.0
    outside = np.nonzero(np.abs(err) > 0.02)[0]
    settle = t[outside[-1] + 1] - t[0] if len(outside) else 0.0
    return overshoot, settle


@pytest.mark.parametrize("speed_kt", [150.0, 300.0])
def test_attitude_loop_step_response(speed_kt):
    alpha0 = 12.0 if speed_kt == 150.0 else 5.0
    for (a0, a1, mu0, mu1) in [(alpha0, alpha0 + 4.0, 0.0, 0.0), (alpha0, alpha0, 0.0, 30.0)]:
        sim = RLVSim([5000.0, 0.0, 0.0, speed_kt * KT, math.radians(-8.0), 0.0],
                     alpha0=math.radians(a0), bank0=math.radians(mu0))
        t0 = sim.read().t
        sim.command(math.radians(a1), math.radians(mu1))
        t, alpha, bank, beta = [], [], [], []
        for _ in range(int(4.0 / sim.dt)):
            s = sim.step()
            t.append(s.t - t0)
            alpha.append(math.degrees(s.alpha))
            bank.append(math.degrees(s.bank))
            beta.append(math.degrees(s.beta))
        t, alpha, bank = np.array(t), np.array(alpha), np.array(bank)
        if a1 != a0:
            overshoot, settle = _step_metrics(t, alpha, a0, a1)
            assert np.max(np.abs(bank)) < 0.05
        else:
            overshoot, settle = _step_metrics(t, bank, mu0, mu1)
            assert np.max(np.abs(alpha - a0)) < 0.2  # bank does not disturb alpha
            assert np.max(np.abs(beta)) < 0.5  # coordinated entry: sideslip stays small
        assert overshoot <= OVERSHOOT_PCT, (speed_kt, a1, mu1, overshoot)
        assert settle <= SETTLE_2PCT_S, (speed_kt, a1, mu1, settle)


def test_steady_turn_is_coordinated_and_bank_is_wind_axis():
    sim = RLVSim([8000.0, 0.0, 0.0, 220 * KT, math.radians(-10.0), 0.0],
                 alpha0=math.radians(10.0), bank0=math.radians(45.0))
    for _ in range(10):
        s = sim.step(120)
        assert abs(math.degrees(s.beta)) < 0.05
    assert math.degrees(s.bank) == pytest.approx(45.0, abs=0.1)
    # Euler roll differs from wind-axis bank when alpha and gamma are not zero.
    assert abs(math.degrees(sim.fdm["attitude/phi-rad"]) - 45.0) > 0.5


def test_steady_wind_ground_minus_air_velocity_is_the_wind():
    wx, wy = -30.0, 12.0  # ft/s: a headwind with a crosswind from the left
    runway = Runway(heading_deg=150.0)
    sim = RLVSim([6000.0, -9000.0, 0.0, 200 * KT, math.radians(-10.0), 0.0],
                 alpha0=math.radians(10.0), runway=runway, wind0=(wx, wy))
    sim.set_wind(wx, wy)
    prev = sim.read()
    for _ in range(5):
        s = sim.step(120)
        fdm = sim.fdm
        track = fdm["flight-path/psi-gt-rad"]
        v_air_h = s.state[3] * math.cos(s.state[4])
        chi_air = s.state[5] + math.radians(runway.heading_deg)
        crab = chi_air - track
        wind_along_track = (wx * math.cos(track - math.radians(150.0)) + wy * math.sin(track - math.radians(150.0)))
        assert fdm["velocities/vg-fps"] - v_air_h * math.cos(crab) == pytest.approx(wind_along_track, abs=1e-6)
        # Runway-frame kinematics: the ground track drifts with the wind.
        dt = s.t - prev.t
        mean = 0.5 * (s.state + prev.state)
        xdot = mean[3] * math.cos(mean[4]) * math.cos(mean[5]) + wx
        ydot = mean[3] * math.cos(mean[4]) * math.sin(mean[5]) + wy
        assert (s.state[1] - prev.state[1]) / dt == pytest.approx(xdot, rel=2e-3)
        assert (s.state[2] - prev.state[2]) / dt == pytest.approx(ydot, abs=0.3)
        prev = s


def test_turbulence_is_reproducible_from_its_seed():
    def fly(seed):
        sim = RLVSim([4000.0, 0.0, 0.0, 200 * KT, math.radians(-10.0), 0.0],
                     alpha0=math.radians(10.0), turbulence=(4, 30.0, seed))
        return np.array([sim.step(12).state for _ in range(50)])
    a, b, c = fly(7), fly(7), fly(8)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_straight_in_glide_touches_down_consistently():
    sim = RLVSim([1000.0, -6000.0, 0.0, 170 * KT, math.radians(-10.5), 0.0], alpha0=math.radians(12.0))
    last = sim.read()
    while sim.touchdown is None and last.t < 120.0:
        before = last
        last = sim.step()
    td = sim.touchdown
    assert td is not None and td.first_contact == "main" and last.main_wow
    assert before.state[0] > 0.0 and last.state[0] <= 0.01
    assert before.t <= td.t <= last.t
    v_sink = -before.state[3] * math.sin(before.state[4])
    assert td.sink_rate == pytest.approx(v_sink, rel=0.02)
    assert td.V == pytest.approx(before.state[3], abs=1.0)
    assert td.x == pytest.approx(before.state[1], abs=before.state[3] * sim.dt * 1.01)
    # Wings level, the only lateral drift is Coriolis on the rotating Earth (2 Omega V
    # sin(lat) = 0.02 ft/s^2 here: about 4 ft in 20 s), which the flat-earth model omits.
    assert abs(td.y) < 6.0 and abs(math.degrees(td.psi)) < 0.2


def test_missing_aircraft_file_is_named(tmp_path):
    with pytest.raises(InputError, match=r"rlv\.xml: aircraft file not found"):
        RLVSim([1000.0, 0.0, 0.0, 300.0, -0.1, 0.0], aircraft_root=tmp_path)


def test_malformed_aircraft_file_is_named(tmp_path):
    dest = tmp_path / "aircraft" / "rlv"
    dest.mkdir(parents=True)
    text = (PROJECT_ROOT / "aircraft" / "rlv" / "rlv.xml").read_text()
    (dest / "rlv.xml").write_text(text[: len(text) // 2])
    with pytest.raises(InputError, match=r"rlv\.xml: JSBSim could not load"):
        RLVSim([1000.0, 0.0, 0.0, 300.0, -0.1, 0.0], aircraft_root=tmp_path)


@pytest.mark.parametrize("state, alpha_deg, match", [
    ([1000.0, 0.0, 0.0, 1100.0, -0.1, 0.0], 8.0, r"Mach 0\.9\d+ .* outside the aero table's Mach range"),
    ([1000.0, 0.0, 0.0, 120.0, -0.1, 0.0], 8.0, r"Mach 0\.1\d+ .* outside the aero table's Mach range"),
    ([1000.0, 0.0, 0.0, 300.0, -0.1, 0.0], 30.0, r"alpha = 30\.0 deg is outside the aero table's alpha range"),
    ([-5.0, 0.0, 0.0, 300.0, -0.1, 0.0], 8.0, r"h = -5\.0 ft is below the runway"),
    ([1000.0, 0.0, float("nan"), 300.0, -0.1, 0.0], 8.0, r"6 finite numbers"),
])
def test_initial_state_outside_the_model_is_refused(state, alpha_deg, match):
    with pytest.raises(InputError, match=match):
        RLVSim(state, alpha0=math.radians(alpha_deg))


def test_quiet_no_banner(capfd):
    RLVSim([1000.0, 0.0, 0.0, 300.0, -0.1, 0.0]).step(10)
    out, _err = capfd.readouterr()
    assert "JSBSim" not in out


@pytest.mark.parametrize("bank_deg, part", [(50.0, "right wing tip"), (-50.0, "left wing tip")])
def test_a_structural_contact_names_the_part_that_struck(bank_deg, part):
    # Banked 50 deg, the low wing tip hangs about 3 ft below the main gear (tip 10.4 ft
    # outboard of and 7.5 ft above the gear: the tips touch first beyond about 36 deg).
    sim = RLVSim([6.0, -500.0, 0.0, 170 * KT, math.radians(-3.0), 0.0], alpha0=math.radians(10.0),
                 bank0=math.radians(bank_deg))
    sim.command(math.radians(10.0), math.radians(bank_deg))
    while sim.touchdown is None and sim.read().t < 10.0:
        sim.step()
    td = sim.touchdown
    assert td is not None and td.first_contact == "structure" and td.part == part


def test_a_gear_contact_names_no_part():
    sim = RLVSim([6.0, -500.0, 0.0, 170 * KT, math.radians(-3.0), 0.0], alpha0=math.radians(10.0))
    while sim.touchdown is None and sim.read().t < 10.0:
        sim.step()
    assert sim.touchdown.first_contact == "main" and sim.touchdown.part == ""
