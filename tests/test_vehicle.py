"""testbed.vehicle reads rlv.xml as JSBSim does, and rejects broken files clearly."""

import hashlib
import os
import re

import numpy as np
import pytest

from testbed.errors import InputError
from testbed.vehicle import default_vehicle_path, load_vehicle

os.environ.setdefault("JSBSIM_DEBUG", "0")
import jsbsim  # noqa: E402


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def fdm():
    fdm = jsbsim.FGFDMExec(str(default_vehicle_path().parents[2]), None)
    assert fdm.load_model("rlv")
    fdm["ic/h-sl-ft"] = 10000.0
    fdm["ic/vc-kts"] = 200.0
    assert fdm.run_ic()  # the mass properties are set up by the first run
    return fdm


def test_mass_and_geometry_agree_with_jsbsim(vehicle, fdm):
    pairs = {
        "inertia/weight-lbs": vehicle.weight_lbf,
        "inertia/mass-slugs": vehicle.mass_slug,
        "inertia/ixx-slugs_ft2": vehicle.ixx_slugft2,
        "inertia/iyy-slugs_ft2": vehicle.iyy_slugft2,
        "inertia/izz-slugs_ft2": vehicle.izz_slugft2,
        "metrics/Sw-sqft": vehicle.S_ft2,
        "metrics/bw-ft": vehicle.span_ft,
        "metrics/cbarw-ft": vehicle.chord_ft,
        "inertia/cg-x-in": vehicle.cg_in[0],
        "inertia/cg-y-in": vehicle.cg_in[1],
        "inertia/cg-z-in": vehicle.cg_in[2],
    }
    for prop, ours in pairs.items():
        assert ours == pytest.approx(fdm[prop], rel=1e-12, abs=1e-12), prop


def test_tables_have_their_shape_and_are_read_only(vehicle):
    assert vehicle.CL.shape == vehicle.CD.shape == (vehicle.alpha_bp_deg.size, vehicle.mach_bp.size)
    assert np.all(np.diff(vehicle.alpha_bp_deg) > 0) and np.all(np.diff(vehicle.mach_bp) > 0)
    with pytest.raises(ValueError):
        vehicle.CL[0, 0] = 1.0


def test_hash_is_the_file_content_hash(vehicle, tmp_path):
    data = default_vehicle_path().read_bytes()
    assert vehicle.sha256 == hashlib.sha256(data).hexdigest()
    changed = tmp_path / "rlv.xml"
    changed.write_bytes(data.replace(b"<wingarea unit=\"FT2\"> 435.0 </wingarea>",
                                     b"<wingarea unit=\"FT2\"> 436.0 </wingarea>"))
    other = load_vehicle(changed)
    assert other.S_ft2 == 436.0 and other.sha256 != vehicle.sha256


def test_folder_and_default_path_do_not_depend_on_cwd(vehicle, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert default_vehicle_path().is_file()
    assert load_vehicle(default_vehicle_path().parent).sha256 == vehicle.sha256
    assert load_vehicle().path == vehicle.path


def test_inch_units_are_converted(tmp_path):
    text = default_vehicle_path().read_text().replace(
        '<wingspan unit="FT"> 30.75 </wingspan>', '<wingspan unit="IN"> 369 </wingspan>')
    path = tmp_path / "rlv.xml"
    path.write_text(text)
    assert load_vehicle(path).span_ft == pytest.approx(30.75)


def _broken(tmp_path, old, new):
    text = default_vehicle_path().read_text()
    assert old in text, old
    path = tmp_path / "broken.xml"
    path.write_text(text.replace(old, new, 1))
    return path


CL_HEADER = "0.2       0.4       0.6       0.8       0.9"
BROKEN = [
    ("<emptywt unit=\"LBS\"> 28915 </emptywt>", "", r"missing <mass_balance/emptywt>"),
    ("<emptywt unit=\"LBS\"> 28915 </emptywt>", "<emptywt unit=\"LBS\"> heavy </emptywt>",
     r"emptywt.*'heavy'.*expected a number"),
    ("<wingarea unit=\"FT2\">", "<wingarea unit=\"M2\">", r"wingarea.*'M2'.*expected one of"),
    ('<table name="aero/coefficient/CD">', '<table name="aero/coefficient/CDx">',
     r"missing table 'aero/coefficient/CD'"),
    ("-5.0     -0.0825   -0.0975   -0.1150   -0.1400   -0.1500",
     "-5.0     -0.0825   -0.0975   -0.1150   -0.1400",
     r"'aero/coefficient/CL' row 1 has 5 numbers, expected 6"),
    ("2.0      0.2290", "1.0e9    0.2290",
     r"'aero/coefficient/CL' alpha breakpoints .* strictly increasing"),
    (CL_HEADER, "0.2       0.4       0.4       0.8       0.9",
     r"'aero/coefficient/CL' Mach breakpoints .* strictly increasing"),
    ("0.2290", "0.2x90", r"'aero/coefficient/CL' row 3 entry 2 is '0.2x90'"),
    ("<independentVar lookup=\"column\">velocities/mach</independentVar>",
     "<independentVar lookup=\"column\">aero/qbar-psf</independentVar>",
     r"'aero/coefficient/CL' has independent variables"),
    ("</fdm_config>", "", r"malformed XML"),
    ('<fcs_function name="fcs/alpha-accel-cmd-rad_sec2">', '<fcs_function name="fcs/alpha-accel">',
     r'missing <fcs_function name="fcs/alpha-accel-cmd-rad_sec2">'),
    ("<product> <value> 4.8 </value> <property>aero/alphadot-rad_sec</property> </product>",
     "<product> <value> 4.8 </value> <property>aero/qdot-rad_sec2</property> </product>",
     r'fcs/alpha-accel-cmd-rad_sec2">: expected <function>.*aero/alphadot-rad_sec'),
    ("<product> <value> 4.8 </value> <property>aero/alphadot-rad_sec</property> </product>",
     "<product> <value> -4.8 </value> <property>aero/alphadot-rad_sec</property> </product>",
     r"c = -4.8.*expected k, c > 0"),
]


@pytest.mark.parametrize("old,new,message", BROKEN)
def test_broken_files_name_the_file_and_the_fault(tmp_path, old, new, message):
    path = _broken(tmp_path, old, new)
    with pytest.raises(InputError, match=message) as info:
        load_vehicle(path)
    assert str(path) in str(info.value)


def test_missing_file_names_it(tmp_path):
    with pytest.raises(InputError, match=re.escape(str(tmp_path / "nope.xml"))):
        load_vehicle(tmp_path / "nope.xml")


def test_cl_and_cd_must_share_breakpoints(tmp_path):
    text = default_vehicle_path().read_text()
    cd_at = text.index('<table name="aero/coefficient/CD">')
    path = tmp_path / "rlv.xml"
    path.write_text(text[:cd_at] + text[cd_at:].replace(CL_HEADER, CL_HEADER + "5", 1))
    with pytest.raises(InputError, match=r"must share their alpha and Mach breakpoints"):
        load_vehicle(path)


def test_the_attitude_loop_is_read_from_the_inner_loop_jsbsim_flies(vehicle):
    """The safety controller predicts with rlv.xml's own inner-loop gains (its comment:
    wn_a = 3 rad/s, zeta_a = 0.8, +-1 rad/s^2; wn_m = 2.5 rad/s, zeta_m = 0.8, +-2 rad/s^2)."""
    k_a, c_a, max_a, k_m, c_m, max_m = vehicle.attitude_loop
    assert (k_a, c_a, max_a) == pytest.approx((3.0 ** 2, 2 * 0.8 * 3.0, 1.0))
    assert (k_m, c_m, max_m) == pytest.approx((2.5 ** 2, 2 * 0.8 * 2.5, 2.0))
