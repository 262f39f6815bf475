"""The RLV in JSBSim, driven and read in the runway frame.

One `RLVSim` is one flight: a fresh FGFDMExec loaded from `aircraft/rlv/` (never the
current directory), placed over the runway, stepped with alpha and bank commands (the
properties `fcs/alpha-cmd-deg` and `fcs/bank-cmd-deg` of the inner loop in rlv.xml).

Altitude h is the height of the lowest main-gear contact point above the runway
(`gear/unit[i]/AGL-ft`), so h = 0 exactly when a main wheel touches, whatever the
attitude; this is the h of the envelope, whose touchdown set lies at h = 0. V, gamma and
psi are air-relative (airspeed, air-path angle, heading of the air-relative velocity),
as in the point-mass model; x and y are ground positions. In calm air psi is the track
heading `flight-path/psi-gt-rad` minus the runway heading. Bank is the wind-axis bank
mu (`fcs/bank-rad`, computed in rlv.xml), not the Euler roll angle.
"""

import functools
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple
from xml.etree import ElementTree as ET

import numpy as np

from testbed.atmosphere import density_speed_of_sound
from testbed.errors import InputError
from testbed.geodesy import Runway, RunwayFrame

os.environ.setdefault("JSBSIM_DEBUG", "0")  # before jsbsim builds an FDM: no banner
import jsbsim  # noqa: E402

PROJECT_ROOT = Path(__file__).resolve().parent.parent
MAIN_GEAR = (0, 1)
NOSE_GEAR = 2
ALPHA_TABLE_DEG = (-5.0, 25.0)
MACH_TABLE = (0.2, 0.9)

# The properties of a full read, resolved once to nodes (a dictionary lookup per read
# otherwise costs more than the step itself).
_READ = (
    "position/lat-geod-rad", "position/long-gc-rad", "position/h-sl-ft",
    "velocities/v-north-fps", "velocities/v-east-fps", "velocities/v-down-fps",
    "atmosphere/total-wind-north-fps", "atmosphere/total-wind-east-fps",
    "atmosphere/total-wind-down-fps", "velocities/vt-fps", "aero/alpha-rad",
    "fcs/bank-rad", "aero/beta-rad", "accelerations/Nz", "velocities/mach",
    "gear/unit[0]/AGL-ft", "gear/unit[1]/AGL-ft",
    "gear/unit[0]/WOW", "gear/unit[1]/WOW", "gear/unit[2]/WOW",
    "contact/unit[3]/WOW", "contact/unit[4]/WOW", "contact/unit[5]/WOW", "contact/unit[6]/WOW",
    "simulation/sim-time-sec", "aero/alphadot-rad_sec", "fcs/bank-dot-rad_sec",
)
# Every contact point (main and nose gear, nose tip, tail, wing tips): their heights
# above the ground decide whether a contact is possible within the next steps.
_CONTACT_AGL = ("gear/unit[0]/AGL-ft", "gear/unit[1]/AGL-ft", "gear/unit[2]/AGL-ft") + tuple(
    f"contact/unit[{i}]/AGL-ft" for i in range(3, 7))
# Bound on how fast any contact point can approach the ground beyond the vehicle's own
# speed (ft/s): rotation (at most ~2 rad/s times the 45 ft from the CG to the nose tip)
# and the change of velocity within one guidance interval, with room to spare.
_POINT_SPEED_MARGIN_FPS = 200.0
# What the loop sets at every guidance step: the commands and the NED wind.
_INPUTS = ("fcs/alpha-cmd-deg", "fcs/bank-cmd-deg", "atmosphere/wind-north-fps", "atmosphere/wind-east-fps",
           "atmosphere/wind-down-fps")
_CLEARANCE_FT = 1.0
_get = jsbsim.FGPropertyNode.get_double_value  # unbound: map(_get, nodes) reads a node list fastest


def _contact(values):
    """Whether the values of the _READ properties show a gear or structure contact (the
    Sample's main_wow, nose_wow or structure_contact)."""
    wow0, wow1, wow2, s3, s4, s5, s6 = values[17:24]
    return wow0 > 0.5 or wow1 > 0.5 or wow2 > 0.5 or s3 + s4 + s5 + s6 > 0.5


class Sample(NamedTuple):
    """One instant of a flight. state = (h, x, y, V, gamma, psi) in ft, ft, ft, ft/s,
    rad, rad (runway frame, V/gamma/psi air-relative); angles in rad; sink rate ft/s
    (positive down, ground-relative); xdot, ydot ground velocity (ft/s) in the runway
    frame; load factor nz in g; wind = (W_x, W_y) ft/s, the total wind JSBSim flies
    (steady plus turbulence) in the runway frame; alpha_rate and bank_rate (rad/s) are the
    inner loop's own (JSBSim's aero/alphadot-rad_sec and the loop's fcs/bank-dot-rad_sec),
    not differences of samples, which a step of the wind makes jump. A NamedTuple: built at
    every guidance step, it must be cheap."""

    t: float
    state: np.ndarray
    alpha: float
    bank: float
    beta: float
    nz: float
    mach: float
    sink_rate: float
    xdot: float
    ydot: float
    main_wow: bool
    nose_wow: bool
    structure_contact: bool
    wind: tuple = (0.0, 0.0)
    alpha_rate: float = 0.0
    bank_rate: float = 0.0


@dataclass(frozen=True)
class Touchdown:
    """First main-gear contact, interpolated to the instant h crosses 0 between the last
    airborne step and the contact step. Units as in Sample; psi wrapped to [-pi, pi)."""

    t: float
    x: float
    y: float
    V: float
    gamma: float
    psi: float
    sink_rate: float
    first_contact: str  # "main", "nose" or "structure"
    part: str = ""  # for a structure contact, which: "nose tip", "tail", "left wing tip", ...


@functools.lru_cache(maxsize=4)
def _structure_names(xml_path):
    """The STRUCTURE contact points of the aircraft file, in file order (JSBSim's
    contact/unit[3..6] after the three gear), named in lower case with spaces, so that a
    structural contact can say what struck. Their number must match _READ's four."""
    try:
        root = ET.parse(xml_path).getroot()
    except ET.ParseError as exc:
        raise InputError(f"{xml_path}: not well-formed XML ({exc})") from None
    names = [c.get("name", "").lower().replace("_", " ")
             for c in root.iter("contact") if c.get("type") == "STRUCTURE"]
    if len(names) != 4:
        raise InputError(f"{xml_path}: expected 4 STRUCTURE contact points (nose tip, tail, wing tips), found {len(names)}")
    return tuple(names)


def wrap_angle(a):
    """Wrap an angle (rad) to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def dcm_body_from_ned(alpha, beta, mu, gamma, chi):
    """Body-from-NED direction cosine matrix for wind-axis angles (rad): heading chi,
    air-path angle gamma, wind-axis bank mu, then alpha and beta."""
    def rx(a):
        c, s = math.cos(a), math.sin(a)
        return np.array([[1, 0, 0], [0, c, s], [0, -s, c]])

    def ry(a):
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])

    def rz(a):
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])

    return ry(alpha) @ rz(-beta) @ rx(mu) @ ry(gamma) @ rz(chi)


def euler_from_dcm(c):
    """(phi, theta, psi) in rad from a body-from-NED matrix (3-2-1 sequence)."""
    return (math.atan2(c[1, 2], c[2, 2]), -math.asin(max(-1.0, min(1.0, c[0, 2]))),
            math.atan2(c[0, 1], c[0, 0]))


class RLVSim:
    """One JSBSim flight of the RLV in the runway frame.

    state0 = (h, x, y, V, gamma, psi): ft above the runway (main gear), ft, ft, ft/s
    airspeed, rad, rad; alpha0 and bank0 (rad) set the initial attitude and the initial
    commands; wind0 = (W_x, W_y) ft/s in the runway frame (the direction the air moves
    towards). turbulence = (severity 0..7, wind at 20 ft in ft/s, seed) switches on
    JSBSim's MIL-F-8785C model (turb-type 3)."""

    def __init__(self, state0, alpha0=math.radians(8.0), bank0=0.0, runway=Runway(),
                 wind0=(0.0, 0.0), dt=1.0 / 120.0, aircraft_root=PROJECT_ROOT,
                 turbulence=None):
        state0 = np.asarray(state0, dtype=float)
        if state0.shape != (6,) or not np.all(np.isfinite(state0)):
            raise InputError(f"initial state must be 6 finite numbers (h, x, y, V, gamma, psi), got {state0!r}")
        self.frame = RunwayFrame(runway)
        self.dt = float(dt)
        self.fdm = self._load(Path(aircraft_root))
        node = self.fdm.get_property_manager().get_node
        self._nodes = [node(p, False) for p in _READ]
        self._contact_agl_nodes = [node(p, False) for p in _CONTACT_AGL]
        self._input_nodes = [node(p, False) for p in _INPUTS]
        self._reach_below_gear_ft = self._contact_reach_ft()
        self._structure_names = _structure_names(Path(aircraft_root) / "aircraft" / "rlv" / "rlv.xml")
        self.jsbsim_s = 0.0  # wall time spent inside fdm.run(), s
        self._check_initial(state0, alpha0)
        self._initialise(state0, alpha0, bank0, wind0, turbulence)
        self._last = self.read()
        self.touchdown = None

    def _load(self, root):
        xml = root / "aircraft" / "rlv" / "rlv.xml"
        if not xml.is_file():
            raise InputError(f"{xml}: aircraft file not found (expected aircraft/rlv/rlv.xml under {root})")
        fdm = jsbsim.FGFDMExec(str(root), None)
        fdm.set_debug_level(0)
        try:
            ok = fdm.load_model("rlv")
        except Exception as exc:  # JSBSim raises BaseException subclasses for XML errors
            raise InputError(f"{xml}: JSBSim could not load the aircraft: {exc}") from None
        if not ok:
            raise InputError(f"{xml}: JSBSim could not load the aircraft (malformed or incomplete XML)")
        fdm.set_dt(self.dt)
        return fdm

    def _check_initial(self, state0, alpha0):
        h, _x, _y, v, gamma, _psi = state0
        if h < 0.0:
            raise InputError(f"initial state: h = {h:.1f} ft is below the runway (expected h >= 0)")
        if v <= 0.0:
            raise InputError(f"initial state: V = {v:.1f} ft/s (expected a positive airspeed)")
        if abs(gamma) >= math.radians(89.0):
            raise InputError(f"initial state: gamma = {math.degrees(gamma):.1f} deg (expected |gamma| < 89 deg)")
        lo, hi = ALPHA_TABLE_DEG
        if not lo <= math.degrees(alpha0) <= hi:
            raise InputError(f"initial alpha = {math.degrees(alpha0):.1f} deg is outside the aero table's alpha range [{lo}, {hi}] deg")
        _rho, a = density_speed_of_sound(self.frame.elevation_ft + h)
        mach = v / a
        if not MACH_TABLE[0] <= mach <= MACH_TABLE[1]:
            raise InputError(f"initial state: V = {v:.1f} ft/s is Mach {mach:.3f} at h = {h:.0f} ft, outside the aero table's Mach range {list(MACH_TABLE)}")

    def _initialise(self, state0, alpha0, bank0, wind0, turbulence):
        h, x, y, v, gamma, psi = (float(s) for s in state0)
        fdm, frame = self.fdm, self.frame
        chi = psi + frame.heading_rad
        c_bn = dcm_body_from_ned(alpha0, 0.0, bank0, gamma, chi)
        phi, theta, psi_body = euler_from_dcm(c_bn)
        lat, lon, _alt = frame.geodetic(x, y, 0.0)
        wn, we = frame.runway_to_ned(*wind0)
        air_ned = v * np.array([math.cos(gamma) * math.cos(chi), math.cos(gamma) * math.sin(chi), -math.sin(gamma)])
        # Height of the CG above the lowest main-gear contact, for this attitude.
        drop = max(self._gear_depth_ft(c_bn, i) for i in MAIN_GEAR)
        fdm["ic/lat-geod-rad"] = lat
        fdm["ic/long-gc-rad"] = lon
        fdm["ic/terrain-elevation-ft"] = frame.elevation_ft
        fdm["ic/phi-rad"], fdm["ic/theta-rad"], fdm["ic/psi-true-rad"] = phi, theta, psi_body
        fdm["ic/vn-fps"], fdm["ic/ve-fps"], fdm["ic/vd-fps"] = air_ned[0] + wn, air_ned[1] + we, air_ned[2]
        fdm["ic/h-agl-ft"] = h + drop  # last: JSBSim recomputes altitude when latitude is set
        # IC wind: magnitude first, then the direction the air moves towards (deg from north).
        fdm["ic/vw-mag-fps"] = math.hypot(wn, we)
        fdm["ic/vw-dir-deg"] = math.degrees(math.atan2(we, wn))
        fdm["fcs/alpha-cmd-deg"] = math.degrees(alpha0)
        fdm["fcs/bank-cmd-deg"] = math.degrees(bank0)
        if turbulence is not None:
            severity, w20_fps, seed = turbulence
            fdm["atmosphere/randomseed"] = int(seed)
            fdm["atmosphere/turb-type"] = 3
            fdm["atmosphere/turbulence/milspec/severity"] = int(severity)
            fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = float(w20_fps)
        # Two passes: the first tells the lift and where the gear really is (JSBSim places
        # the IC altitude at its own reference point), the second corrects the altitude
        # and sets the body rates of the point-mass flight path (alpha and mu steady).
        self._run_ic()
        fdm["ic/h-agl-ft"] = fdm["ic/h-agl-ft"] + h - min(fdm[f"gear/unit[{i}]/AGL-ft"] for i in MAIN_GEAR)
        lift_per_mass = fdm["aero/force/lift-lbs"] / fdm["inertia/mass-slugs"]
        g = fdm["accelerations/gravity-ft_sec2"]
        gamma_dot = (lift_per_mass * math.cos(bank0) - g * math.cos(gamma)) / v
        chi_dot = lift_per_mass * math.sin(bank0) / (v * math.cos(gamma))
        rates_wind = np.array([-chi_dot * math.sin(gamma),
                               gamma_dot * math.cos(bank0) + chi_dot * math.cos(gamma) * math.sin(bank0),
                               -gamma_dot * math.sin(bank0) + chi_dot * math.cos(gamma) * math.cos(bank0)])
        c_bw = dcm_body_from_ned(alpha0, 0.0, 0.0, 0.0, 0.0)
        fdm["ic/p-rad_sec"], fdm["ic/q-rad_sec"], fdm["ic/r-rad_sec"] = c_bw @ rates_wind
        self._run_ic()

    def _run_ic(self):
        if not self.fdm.run_ic():
            raise InputError("JSBSim rejected the initial condition")

    def _gear_depth_ft(self, c_bn, unit):
        """Vertical distance (ft, positive down) from the CG to a gear contact point."""
        cg = self.fdm
        dx = (cg[f"gear/unit[{unit}]/x-position"] - cg["inertia/cg-x-in"]) / 12.0
        dy = (cg[f"gear/unit[{unit}]/y-position"] - cg["inertia/cg-y-in"]) / 12.0
        dz = (cg[f"gear/unit[{unit}]/z-position"] - cg["inertia/cg-z-in"]) / 12.0
        r_body = np.array([-dx, dy, -dz])  # structural (aft, right, up) to body (fwd, right, down)
        return float((c_bn.T @ r_body)[2])

    def set_wind(self, wx_fps, wy_fps):
        """Steady wind in the runway frame (ft/s, the direction the air moves towards),
        applied as JSBSim's NED wind from the next step on."""
        wn, we = self.frame.runway_to_ned(wx_fps, wy_fps)
        _a, _b, north, east, down = self._input_nodes
        north.set_double_value(wn)
        east.set_double_value(we)
        down.set_double_value(0.0)

    def command(self, alpha_rad, bank_rad):
        """Angle-of-attack and wind-axis bank commands (rad) for the inner loop."""
        alpha, bank = self._input_nodes[0], self._input_nodes[1]
        alpha.set_double_value(math.degrees(alpha_rad))
        bank.set_double_value(math.degrees(bank_rad))

    def step(self, n=1):
        """Advance n flight-model steps; returns the new Sample. Stops early, with
        `touchdown` set, at the first ground contact of any gear or structure.

        While every contact point is higher than it can descend in n steps, the steps
        run back to back with nothing read in between (the cheap path, most of a flight);
        nearer the ground every step's properties are read, so that the first contact is
        caught on the step it happens and interpolated from the step before (a Sample is
        made only of the steps that need one: the last, and those two at a contact)."""
        fdm, clock = self.fdm, time.perf_counter
        if self._clear_of_ground(n):
            t0 = clock()
            for _ in range(n):
                if not fdm.run():
                    self.jsbsim_s += clock() - t0
                    raise RuntimeError("JSBSim stopped the simulation")
            self.jsbsim_s += clock() - t0
            self._last = self.read()
            return self._last
        nodes, before = self._nodes, None  # before: the properties of the step before, None for self._last
        for _ in range(n):
            t0 = clock()
            ok = fdm.run()
            self.jsbsim_s += clock() - t0
            if not ok:
                raise RuntimeError("JSBSim stopped the simulation")
            values = tuple(map(_get, nodes))
            if self.touchdown is None and _contact(values):
                now = self._sample(values)
                self.touchdown = self._interpolate_touchdown(self._last if before is None else self._sample(before), now,
                                                             self._struck_part(values))
                self._last = now
                return now
            before = values
        if before is not None:
            self._last = self._sample(before)
        return self._last

    def _clear_of_ground(self, n):
        """Whether no contact point can reach the ground within n steps: its height
        above the ground exceeds n dt times (ground speed + a rotation margin). High up,
        the main-gear height less the farthest any contact point can be below the main
        gear decides without reading a property; lower, the contact heights do."""
        last = self._last
        speed = math.sqrt(last.xdot * last.xdot + last.ydot * last.ydot + last.sink_rate * last.sink_rate)
        reach = n * self.dt * (speed + _POINT_SPEED_MARGIN_FPS) + _CLEARANCE_FT
        if last.state[0] - self._reach_below_gear_ft > reach:
            return True
        return min(c.get_double_value() for c in self._contact_agl_nodes) > reach

    def _contact_reach_ft(self):
        """The largest distance (ft) from a main-gear contact point to any contact point:
        in any attitude no contact point is further below the main gear."""
        def position(unit):
            base = f"gear/unit[{unit}]" if unit < 3 else f"contact/unit[{unit}]"
            return np.array([self.fdm[f"{base}/{axis}-position"] for axis in "xyz"]) / 12.0
        points = [position(i) for i in range(len(_CONTACT_AGL))]
        return max(float(np.linalg.norm(p - points[m])) for m in MAIN_GEAR for p in points)

    def read(self):
        """The current Sample, computed from JSBSim's properties."""
        return self._sample(map(_get, self._nodes))

    def _sample(self, values):
        """The Sample of the values of the _READ properties, in their order."""
        (lat, lon, alt, vn, ve, vd, wn, we, wd, vt, alpha, bank, beta, nz, mach,
         agl0, agl1, wow0, wow1, wow2, s3, s4, s5, s6, t, alpha_rate, bank_rate) = values
        frame = self.frame
        x, y, _h = frame.position(lat, lon, alt)
        an, ae, ad = vn - wn, ve - we, vd - wd
        gamma = math.atan2(-ad, math.sqrt(an * an + ae * ae))
        psi = wrap_angle(math.atan2(ae, an) - frame.heading_rad)
        c, s = frame.cos_h, frame.sin_h
        return Sample(t, np.array((agl0 if agl0 < agl1 else agl1, x, y, vt, gamma, psi)),
                      alpha, bank, beta, nz, mach, vd, vn * c + ve * s, -vn * s + ve * c,
                      wow0 > 0.5 or wow1 > 0.5, wow2 > 0.5, s3 + s4 + s5 + s6 > 0.5,
                      (wn * c + we * s, -wn * s + we * c), alpha_rate, bank_rate)

    def _struck_part(self, values):
        """The name of the first structure contact point touching in the _READ values
        (the aircraft file's contact name, lower case, e.g. "left wing tip"), or ""."""
        for name, wow in zip(self._structure_names, values[20:24]):
            if wow > 0.5:
                return name
        return ""

    def _interpolate_touchdown(self, before, after, part=""):
        """The Touchdown between the airborne sample `before` and the contact sample
        `after`; part: the structure point that struck (_struck_part, "" for a gear)."""
        h0, h1 = before.state[0], after.state[0]
        f = 1.0 if h0 <= h1 else min(1.0, max(0.0, h0 / (h0 - h1)))
        s = before.state + f * (after.state - before.state)
        dpsi = wrap_angle(after.state[5] - before.state[5])
        kind = "structure" if after.structure_contact else ("main" if after.main_wow else "nose")
        return Touchdown(t=before.t + f * (after.t - before.t), x=s[1], y=s[2], V=s[3],
                         gamma=s[4], psi=wrap_angle(before.state[5] + f * dpsi),
                         sink_rate=before.sink_rate + f * (after.sink_rate - before.sink_rate),
                         first_contact=kind, part=part)

