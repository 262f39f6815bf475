"""The point-mass atmosphere is the one JSBSim flies; the paper's fit is measurably not."""

import math
import os

import numpy as np
import pytest

from testbed.atmosphere import (EARTH_RADIUS_FT, G0_FPS2, density_speed_of_sound,
                                exponential_density_speed_of_sound, gravity_fps2, us1976)
from testbed.vehicle import default_vehicle_path

os.environ.setdefault("JSBSIM_DEBUG", "0")
import jsbsim  # noqa: E402

PROPS = ("atmosphere/T-R", "atmosphere/P-psf", "atmosphere/rho-slugs_ft3", "atmosphere/a-fps")


@pytest.fixture(scope="module")
def jsbsim_atmosphere():
    """JSBSim's (T, P, rho, a) at 0 to 40,000 ft every 1,000 ft, altitudes (41,)."""
    fdm = jsbsim.FGFDMExec(str(default_vehicle_path().parents[2]), None)
    assert fdm.load_model("rlv")
    altitudes = np.arange(0.0, 40001.0, 1000.0)
    rows = []
    for h in altitudes:
        fdm["ic/h-sl-ft"] = h
        fdm["ic/vc-kts"] = 200.0
        assert fdm.run_ic()
        assert fdm["position/h-sl-ft"] == pytest.approx(h, abs=1e-6)
        rows.append([fdm[p] for p in PROPS])
    return altitudes, np.array(rows)


def test_us1976_matches_jsbsim(jsbsim_atmosphere):
    altitudes, ref = jsbsim_atmosphere
    ours = np.array([us1976(h) for h in altitudes])
    rel = np.abs(ours / ref - 1.0)
    worst = rel.max(axis=0)
    print("worst relative error T, P, rho, a:", worst)
    assert worst[2] < 5e-3 and worst[3] < 5e-3  # the contract
    assert np.all(worst < 1e-10)  # what the same formulas actually achieve
    rho_a = np.array([density_speed_of_sound(h) for h in altitudes])
    np.testing.assert_array_equal(rho_a, ours[:, 2:])


def test_standard_atmosphere_landmarks():
    t, p, rho, a = us1976(0.0)
    assert (t, p) == (518.67, 2116.228)
    assert a == pytest.approx(math.sqrt(1.4 * p / rho), rel=1e-14)
    # the tropopause is at 11 km geopotential, 11.019 km geometric; isothermal above
    tropopause_ft = 11000.0 / 0.3048 * 6356766.0 / (6356766.0 - 11000.0)
    assert us1976(tropopause_ft)[0] == pytest.approx(389.97, abs=1e-9)
    assert us1976(tropopause_ft + 5000.0)[0] == pytest.approx(389.97, abs=1e-9)
    assert us1976(tropopause_ft - 5000.0)[0] > 389.97 + 10.0
    # pressure and density decrease with altitude, continuously across layer bases
    hs = np.linspace(-1000.0, 150000.0, 3001)
    table = np.array([us1976(h) for h in hs])
    assert np.all(np.diff(table[:, 1]) < 0.0) and np.all(np.diff(table[:, 2]) < 0.0)
    for h in (tropopause_ft, 65616.7979 * 6356766.0 / (6356766.0 - 20000.0)):
        below, above = us1976(h - 1e-6), us1976(h + 1e-6)
        np.testing.assert_allclose(below, above, rtol=1e-9)


def test_exponential_fit_departure():
    hs = np.arange(0.0, 50001.0, 10.0)
    ratio = np.array([exponential_density_speed_of_sound(h)[0] / density_speed_of_sound(h)[0]
                      for h in hs]) - 1.0
    in_domain = hs <= 35000.0
    print(f"exponential fit vs US1976 density: {ratio[in_domain].min():+.2%} at "
          f"{hs[in_domain][ratio[in_domain].argmin()]:.0f} ft within 0-35,000 ft; "
          f"{ratio.max():+.2%} at {hs[ratio.argmax()]:.0f} ft up to 50,000 ft")
    assert abs(ratio[0]) < 1e-4  # the fit's rho0 is the standard sea-level density
    # LGBB.md: "up to ~16 %" below 50,000 ft
    assert 0.14 < np.abs(ratio).max() < 0.17
    # the speed of sound is the standard atmosphere's in both options
    for h in (0.0, 12345.0, 40000.0):
        assert exponential_density_speed_of_sound(h)[1] == density_speed_of_sound(h)[1]


def test_gravity_inverse_square():
    assert gravity_fps2(0.0) == G0_FPS2
    assert gravity_fps2(EARTH_RADIUS_FT * (math.sqrt(2.0) - 1.0)) == pytest.approx(G0_FPS2 / 2)
    hs = np.linspace(0.0, 50000.0, 11)
    assert np.all(np.diff([gravity_fps2(h) for h in hs]) < 0.0)
