"""JSBSim against the point-mass model: flown side by side from the same state with the
same constant commands in calm air, how far apart do they end up? The residual is the
inner loop's finite stiffness, the rotating WGS84 Earth and its gravity model, none of
which the flat-earth point-mass model has. Used by tests/test_model_agreement.py and
benchmarks/compare_models.py.
"""
import math

import numpy as np

from testbed.geodesy import Runway
from testbed.pointmass import make_params, simulate
from testbed.sim import RLVSim
from testbed.units import FPS_PER_KT
from testbed.vehicle import load_vehicle

# name: (h ft, V kt, gamma deg, alpha deg, bank deg)
CASES = {
    "straight glide": (10000.0, 250.0, -8.0, 8.0, 0.0),
    "30 deg banked turn": (10000.0, 220.0, -10.0, 10.0, 30.0),
    "high-alpha slow flight": (5000.0, 150.0, -10.0, 16.0, 0.0),
}


def compare(h, v_kt, gamma_deg, alpha_deg, bank_deg, seconds=30.0):
    """Largest differences over `seconds` of flight: distance flown (%), speed (kt),
    flight-path angle and heading (deg), and the final position error (ft)."""
    runway = Runway()
    state0 = np.array([h, -10000.0, 0.0, v_kt * FPS_PER_KT, math.radians(gamma_deg), 0.0])
    alpha, bank = math.radians(alpha_deg), math.radians(bank_deg)
    sim = RLVSim(state0, alpha0=alpha, bank0=bank, runway=runway)
    jsb = np.array([sim.read().state] + [sim.step().state for _ in range(round(seconds / sim.dt))])
    _t, pm = simulate(make_params(load_vehicle(), runway.elevation_ft), state0, (alpha, bank), dt=sim.dt, t_end=seconds)
    path = [float(np.sum(np.hypot(np.diff(s[:, 1]), np.diff(s[:, 2])))) for s in (jsb, pm)]
    return dict(distance_error_pct=100.0 * abs(path[0] - path[1]) / path[1],
                speed_error_kt=float(np.max(np.abs(jsb[:, 3] - pm[:, 3])) / FPS_PER_KT),
                gamma_error_deg=math.degrees(float(np.max(np.abs(jsb[:, 4] - pm[:, 4])))),
                heading_error_deg=math.degrees(float(np.max(np.abs(np.angle(np.exp(1j * (jsb[:, 5] - pm[:, 5]))))))),
                final_position_error_ft=float(np.linalg.norm(jsb[-1, :3] - pm[-1, :3])))
