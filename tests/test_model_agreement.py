"""JSBSim and the point-mass model, flown side by side from the same state with the same
constant commands in calm air for 30 s, agree (issue tolerances: 1.5 % in distance
flown, 3 kt, 1 deg of flight-path angle, 2 deg of heading). The residual differences are
the inner loop's finite stiffness, the rotating WGS84 Earth and its gravity model, none
of which the flat-earth point-mass model has."""

import math

import numpy as np
import pytest

from testbed.geodesy import Runway
from testbed.pointmass import make_params, simulate
from testbed.sim import RLVSim
from testbed.units import FPS_PER_KT
from testbed.vehicle import load_vehicle

CASES = {
    # name: (h ft, V kt, gamma deg, alpha deg, bank deg)
    "straight glide": (10000.0, 250.0, -8.0, 8.0, 0.0),
    "30 deg banked turn": (10000.0, 220.0, -10.0, 10.0, 30.0),
    "high-alpha slow flight": (5000.0, 150.0, -10.0, 16.0, 0.0),
}


def _path_length(states):
    return float(np.sum(np.hypot(np.diff(states[:, 1]), np.diff(states[:, 2]))))


@pytest.mark.parametrize("case", CASES)
def test_jsbsim_and_point_mass_agree_for_30_s(case):
    h, v_kt, gamma_deg, alpha_deg, bank_deg = CASES[case]
    runway = Runway()
    state0 = np.array([h, -10000.0, 0.0, v_kt * FPS_PER_KT, math.radians(gamma_deg), 0.0])
    alpha, bank = math.radians(alpha_deg), math.radians(bank_deg)
    sim = RLVSim(state0, alpha0=alpha, bank0=bank, runway=runway)
    jsb = [sim.read().state]
    for _ in range(round(30.0 / sim.dt)):
        jsb.append(sim.step().state)
    jsb = np.array(jsb)
    assert sim.read().t == pytest.approx(30.0, abs=1e-6)

    params = make_params(load_vehicle(), runway_elevation_ft=runway.elevation_ft)
    _t, pm = simulate(params, state0, (alpha, bank), dt=sim.dt, t_end=30.0)
    assert pm.shape == jsb.shape

    distance_error = abs(_path_length(jsb) - _path_length(pm)) / _path_length(pm)
    speed_error_kt = np.max(np.abs(jsb[:, 3] - pm[:, 3])) / FPS_PER_KT
    gamma_error_deg = math.degrees(np.max(np.abs(jsb[:, 4] - pm[:, 4])))
    heading_error_deg = math.degrees(np.max(np.abs(np.angle(np.exp(1j * (jsb[:, 5] - pm[:, 5]))))))
    assert distance_error <= 0.015
    assert speed_error_kt <= 3.0
    assert gamma_error_deg <= 1.0
    assert heading_error_deg <= 2.0
    if bank_deg:
        # The turn really turned (about 0.45 rad in 30 s), in both models alike.
        assert pm[-1, 5] > 0.3 and jsb[-1, 5] > 0.3
