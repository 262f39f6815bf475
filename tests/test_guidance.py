"""Nominal guidance: the C_L inversion it flies through, and the approach landing on its own."""

import math

import numpy as np
import pytest

from testbed.aero import alpha_for_lift_coefficient, coefficients, coefficients_for_lift
from testbed.cli import main
from testbed.closedloop import fly
from testbed.constraints import TouchdownLimits
from testbed.geodesy import Runway
from testbed.guidance import Approach
from testbed.sim import RLVSim
from testbed.units import FPS_PER_KT
from testbed.vehicle import load_vehicle

VEHICLE = load_vehicle()


@pytest.mark.parametrize("mach", [0.2, 0.33, 0.6])
def test_alpha_for_lift_coefficient_inverts_the_table(mach):
    v = VEHICLE
    for alpha_deg in np.linspace(-5.0, 25.0, 31):
        cl, _cd = coefficients(math.radians(alpha_deg), mach, v.alpha_bp_deg, v.mach_bp, v.CL, v.CD)
        back = alpha_for_lift_coefficient(cl, mach, v.alpha_bp_deg, v.mach_bp, v.CL)
        assert math.degrees(back) == pytest.approx(alpha_deg, abs=1e-9)
    # Beyond the table: clamped to its alpha range.
    assert math.degrees(alpha_for_lift_coefficient(-1.0, mach, v.alpha_bp_deg, v.mach_bp, v.CL)) == -5.0
    assert math.degrees(alpha_for_lift_coefficient(5.0, mach, v.alpha_bp_deg, v.mach_bp, v.CL)) == 25.0


@pytest.mark.parametrize("mach", [0.1, 0.2, 0.47, 0.9, 1.2])
def test_coefficients_for_lift_are_the_coefficients_at_the_inverted_alpha(mach):
    """The marches' one-pass lookup (C_L and C_D at the clipped alpha that gives a C_L)
    against the two-step path it replaces, over the whole C_L range and beyond it, with
    the alpha box clipping on both sides and the Mach cells off the table's ends."""
    v = VEHICLE
    for lo_deg, hi_deg in ((0.0, 20.0), (-5.0, 25.0), (3.0, 11.0)):
        lo, hi = math.radians(lo_deg), math.radians(hi_deg)
        for cl in np.linspace(-1.0, 2.5, 351):
            alpha = min(max(alpha_for_lift_coefficient(cl, mach, v.alpha_bp_deg, v.mach_bp, v.CL), lo), hi)
            want = coefficients(alpha, mach, v.alpha_bp_deg, v.mach_bp, v.CL, v.CD)
            got = coefficients_for_lift(cl, mach, lo, hi, v.alpha_bp_deg, v.mach_bp, v.CL, v.CD)
            assert got == pytest.approx(want, rel=1e-12, abs=1e-14)


@pytest.mark.parametrize("state0, wind", [
    ((4000.0, -25000.0, 1500.0, 250.0, -9.0, -5.0), (0.0, 0.0)),
    ((2500.0, -15000.0, -800.0, 230.0, -8.0, 8.0), (0.0, 0.0)),
    ((8000.0, -45000.0, 3000.0, 280.0, -10.0, 0.0), (-15.0, 8.0)),
    # a 30 ft/s headwind: before stop 33 the ground path's angle was flown as the air-path
    # angle, and this one touched down about 110 ft short of the box
    ((3000.0, -19000.0, 400.0, 245.0, -9.0, 3.0), (-30.0, 10.0)),
    ((3000.0, -19000.0, 400.0, 245.0, -9.0, 3.0), (15.0, -5.0)),  # a tailwind
])
def test_approach_lands_within_every_constraint_on_its_own(state0, wind):
    h, x, y, v_kt, gamma_deg, psi_deg = state0
    runway = Runway()
    sim = RLVSim([h, x, y, v_kt * FPS_PER_KT, math.radians(gamma_deg), math.radians(psi_deg)],
                 alpha0=math.radians(6.0), runway=runway, wind0=wind)
    flight = fly(sim, Approach.for_vehicle(VEHICLE, runway.elevation_ft))
    assert flight.touchdown is not None
    results = TouchdownLimits().check(flight.touchdown)
    assert all(ok for _v, _l, ok in results.values()), results
    assert np.all(flight.commands[:, 0] >= 0.0) and np.all(flight.commands[:, 0] <= math.radians(20.0))


def test_glide_command_prints_the_touchdown_figures(capsys):
    assert main(["glide"]) == 0
    out = capsys.readouterr().out
    for name in ("sink rate", "speed", "x", "y", "heading", "landed within every constraint"):
        assert name in out


def test_glide_command_reports_bad_input_without_a_traceback(capsys):
    assert main(["glide", "--speed-kt", "60"]) == 2
    err = capsys.readouterr().err
    assert "glideback: error: initial state" in err and "Mach" in err
