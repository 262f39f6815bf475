"""The vehicle's mass, geometry and aero tables, read from the JSBSim aircraft file.

`aircraft/rlv/rlv.xml` is the single source of these numbers: JSBSim flies it and the
point-mass model reads the same values here, so the two cannot drift apart. The content
hash identifies the vehicle in envelope cache keys.
"""

import hashlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from testbed.errors import InputError
from testbed.units import IN_PER_FT, LBM_PER_SLUG

PROJECT_ROOT = Path(__file__).resolve().parent.parent

# unit attribute -> factor to the internal unit, per kind of quantity; the first entry of
# each kind is JSBSim's default when the attribute is absent.
_UNITS = {
    "area_ft2": {"FT2": 1.0},
    "length_ft": {"FT": 1.0, "IN": 1.0 / IN_PER_FT},
    "weight_lbf": {"LBS": 1.0},
    "inertia_slugft2": {"SLUG*FT2": 1.0},
    "location_in": {"IN": 1.0, "FT": IN_PER_FT},
}
_ROW_VAR = "aero/alpha-deg"
_COLUMN_VAR = "velocities/mach"
# The attitude-command inner loop's channels: each asks for the angular acceleration
# k (command - angle) - c rate, clipped to +-limit (rad/s^2). The safety controller's lead
# predicts the attitude with them (testbed.safety.predict), so they are read from the file
# JSBSim flies: (function name, the angle and rate properties it must use).
ATTITUDE_LOOP_FUNCTIONS = (
    ("fcs/alpha-accel-cmd-rad_sec2", "fcs/alpha-cmd-rad", "aero/alpha-rad", "aero/alphadot-rad_sec"),
    ("fcs/bank-accel-cmd-rad_sec2", "fcs/bank-cmd-rad", "fcs/bank-rad", "fcs/bank-dot-rad_sec"),
)


@dataclass(frozen=True, eq=False)
class Vehicle:
    """Mass and geometry in lbf, slug, slug ft^2, ft^2, ft; CG (x, y, z) in inches in the
    structural frame; aero tables CL[i, j], CD[i, j] at alpha_bp_deg[i] (deg) and
    mach_bp[j]. Arrays are read-only. sha256 is the hex digest of the file's bytes."""

    path: Path
    sha256: str
    weight_lbf: float
    mass_slug: float
    ixx_slugft2: float
    iyy_slugft2: float
    izz_slugft2: float
    S_ft2: float
    span_ft: float
    chord_ft: float
    cg_in: tuple
    alpha_bp_deg: np.ndarray
    mach_bp: np.ndarray
    CL: np.ndarray
    CD: np.ndarray
    attitude_loop: tuple  # ATTITUDE_LOOP_FUNCTIONS' gains: (k 1/s^2, c 1/s, limit rad/s^2) for alpha, then bank


def default_vehicle_path() -> Path:
    """`aircraft/rlv/rlv.xml` under the project root (the parent of the `testbed`
    package), whatever the current directory."""
    return PROJECT_ROOT / "aircraft" / "rlv" / "rlv.xml"


def load_vehicle(path=None) -> Vehicle:
    """Read a JSBSim aircraft file, or the folder holding it (`<folder>/<folder>.xml`, as
    JSBSim lays aircraft out); the project's RLV by default. Raises InputError naming the
    file and what is missing or malformed."""
    path = Path(default_vehicle_path() if path is None else path)
    if path.is_dir():
        path = path / f"{path.name}.xml"
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{path}: cannot read the aircraft file ({exc.strerror})") from None
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise InputError(f"{path}: malformed XML ({exc})") from None
    if root.tag != "fdm_config":
        raise InputError(f"{path}: root element is <{root.tag}>, expected <fdm_config>")

    weight = _quantity(root, path, "mass_balance/emptywt", "weight_lbf")
    alpha_bp, mach_bp, cl = _table(root, path, "aero/coefficient/CL")
    alpha_cd, mach_cd, cd = _table(root, path, "aero/coefficient/CD")
    if not (np.array_equal(alpha_bp, alpha_cd) and np.array_equal(mach_bp, mach_cd)):
        raise InputError(f"{path}: tables aero/coefficient/CL and aero/coefficient/CD must "
                         "share their alpha and Mach breakpoints")
    return Vehicle(
        path=path.resolve(),
        sha256=hashlib.sha256(data).hexdigest(),
        weight_lbf=weight,
        mass_slug=weight / LBM_PER_SLUG,
        ixx_slugft2=_quantity(root, path, "mass_balance/ixx", "inertia_slugft2"),
        iyy_slugft2=_quantity(root, path, "mass_balance/iyy", "inertia_slugft2"),
        izz_slugft2=_quantity(root, path, "mass_balance/izz", "inertia_slugft2"),
        S_ft2=_quantity(root, path, "metrics/wingarea", "area_ft2"),
        span_ft=_quantity(root, path, "metrics/wingspan", "length_ft"),
        chord_ft=_quantity(root, path, "metrics/chord", "length_ft"),
        cg_in=_cg_in(root, path),
        alpha_bp_deg=alpha_bp,
        mach_bp=mach_bp,
        CL=cl,
        CD=cd,
        attitude_loop=tuple(v for channel in ATTITUDE_LOOP_FUNCTIONS for v in _loop_channel(root, path, *channel)),
    )


def _number(text, path, what) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{path}: {what} is {(text or '').strip()!r}, expected a number") from None
    if not np.isfinite(value):
        raise InputError(f"{path}: {what} is {text!r}, expected a finite number")
    return value


def _factor(element, path, key, kind) -> float:
    units = _UNITS[kind]
    unit = element.get("unit", next(iter(units)))
    if unit not in units:
        raise InputError(f"{path}: <{key}> has unit {unit!r}, expected one of {sorted(units)}")
    return units[unit]


def _element(root, path, key):
    element = root.find(key)
    if element is None:
        raise InputError(f"{path}: missing <{key}>")
    return element


def _quantity(root, path, key, kind) -> float:
    """The number in element `key` converted to the internal unit of `kind`; it must be
    positive (a mass, an inertia, an area or a length)."""
    element = _element(root, path, key)
    value = _number(element.text, path, f"<{key}>") * _factor(element, path, key, kind)
    if not value > 0.0:
        raise InputError(f"{path}: <{key}> is {element.text.strip()!r}, expected a positive number")
    return value


def _cg_in(root, path) -> tuple:
    key = "mass_balance/location[@name='CG']"
    location = _element(root, path, key)
    factor = _factor(location, path, key, "location_in")
    return tuple(_number(_element(root, path, f"{key}/{axis}").text, path,
                         f"<{key}/{axis}>") * factor for axis in ("x", "y", "z"))


def _table(root, path, name):
    """(row breakpoints, column breakpoints, values[row, column]) of a 2-D table with
    alpha (deg) as row and Mach as column variable, checked for shape and order."""
    key = f"aerodynamics//table[@name='{name}']"
    table = root.find(key)
    if table is None:
        raise InputError(f"{path}: missing table {name!r} (<table name=\"{name}\"> inside "
                         "<aerodynamics>)")
    variables = {v.get("lookup", "row"): (v.text or "").strip()
                 for v in table.findall("independentVar")}
    expected = {"row": _ROW_VAR, "column": _COLUMN_VAR}
    if variables != expected:
        raise InputError(f"{path}: table {name!r} has independent variables {variables}, "
                         f"expected {expected}")
    data = table.find("tableData")
    lines = [] if data is None or data.text is None else \
        [line.split() for line in data.text.splitlines() if line.strip()]
    if len(lines) < 3:
        raise InputError(f"{path}: table {name!r} needs a line of Mach breakpoints and at "
                         f"least 2 alpha rows in <tableData>, found {len(lines)} lines")
    mach = np.array([_number(t, path, f"table {name!r} Mach breakpoint {j + 1}")
                     for j, t in enumerate(lines[0])])
    rows = []
    for i, line in enumerate(lines[1:], start=1):
        if len(line) != mach.size + 1:
            raise InputError(f"{path}: table {name!r} row {i} has {len(line)} numbers, "
                             f"expected {mach.size + 1} (alpha and one value per Mach "
                             "breakpoint)")
        rows.append([_number(t, path, f"table {name!r} row {i} entry {j + 1}")
                     for j, t in enumerate(line)])
    rows = np.array(rows)
    for label, bp in (("Mach", mach), ("alpha", rows[:, 0])):
        if bp.size < 2 or np.any(np.diff(bp) <= 0.0):
            raise InputError(f"{path}: table {name!r} {label} breakpoints {bp.tolist()} "
                             "must be at least 2 and strictly increasing")
    alpha, values = rows[:, 0].copy(), rows[:, 1:].copy()
    for array in (alpha, mach, values):
        array.flags.writeable = False
    return alpha, mach, values


def _loop_channel(root, path, name, command, angle, rate):
    """(k, c, limit) of the inner-loop function `name`, which must read
    k (command - angle) - c rate clipped to [-limit, limit] (ATTITUDE_LOOP_FUNCTIONS)."""
    expected = (f"expected <function><difference><product><value>k</value><difference><property>{command}"
                f"</property><property>{angle}</property></difference></product><product><value>c</value>"
                f"<property>{rate}</property></product></difference></function> and <clipto> -limit, limit")
    fn = root.find(f"flight_control//fcs_function[@name='{name}']")
    if fn is None:
        raise InputError(f"{path}: missing <fcs_function name=\"{name}\"> in <flight_control> (the attitude "
                         "loop the safety controller predicts with)")
    products = fn.findall("function/difference/product")
    props = [[(p.text or "").strip() for p in product.iter("property")] for product in products]
    values = [product.find("value") for product in products]
    lo, hi = fn.find("clipto/min"), fn.find("clipto/max")
    if (len(products) != 2 or props != [[command, angle], [rate]] or None in values or lo is None or hi is None
            or products[0].find("difference") is None):
        raise InputError(f"{path}: <fcs_function name=\"{name}\">: {expected}")
    k, c = (_number(v.text, path, f"{name} gain") for v in values)
    low, high = _number(lo.text, path, f"{name} clipto min"), _number(hi.text, path, f"{name} clipto max")
    if not (k > 0.0 and c > 0.0 and high > 0.0 and low == -high):
        raise InputError(f"{path}: <fcs_function name=\"{name}\">: k = {k:g}, c = {c:g}, clipto [{low:g}, "
                         f"{high:g}]: expected k, c > 0 and a clip symmetric about 0")
    return k, c, high
