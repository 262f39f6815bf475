"""JSBSim and the point-mass model (testbed.model_check), flown side by side from the same state with the same
constant commands in calm air for 30 s, agree within the issue's tolerances: 1.5 % in
distance flown, 3 kt, 1 deg of flight-path angle, 2 deg of heading."""

import math

import numpy as np
import pytest

from testbed.model_check import CASES, compare
from testbed.pointmass import make_params, simulate
from testbed.sim import RLVSim
from testbed.units import FPS_PER_KT
from testbed.vehicle import load_vehicle


@pytest.mark.parametrize("case", CASES)
def test_jsbsim_and_point_mass_agree_for_30_s(case):
    errors = compare(*CASES[case])
    assert errors["distance_error_pct"] <= 1.5
    assert errors["speed_error_kt"] <= 3.0
    assert errors["gamma_error_deg"] <= 1.0
    assert errors["heading_error_deg"] <= 2.0


def test_the_turn_turns_in_both_models():
    """The banked case is a real turn (a test that always passed with bank ignored would
    not be worth much): 30 deg of bank at 220 kt turns about 25 deg in 30 s."""
    h, v_kt, gamma_deg, alpha_deg, bank_deg = CASES["30 deg banked turn"]
    state0 = np.array([h, -10000.0, 0.0, v_kt * FPS_PER_KT, math.radians(gamma_deg), 0.0])
    sim = RLVSim(state0, alpha0=math.radians(alpha_deg), bank0=math.radians(bank_deg))
    sim.step(round(30.0 / sim.dt))
    _t, pm = simulate(make_params(load_vehicle(), 10.0), state0, (math.radians(alpha_deg), math.radians(bank_deg)),
                      dt=sim.dt, t_end=30.0)
    assert math.degrees(sim.read().state[5]) > 20.0 and math.degrees(pm[-1, 5]) > 20.0
