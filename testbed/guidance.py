"""Nominal guidance laws: what flies the vehicle when the safety controller lets it.

A guidance law maps a Sample (testbed.sim) to (alpha, bank) commands in rad. `Approach`
is a sensible landing guidance for this vehicle (L/D near 6): a steep glide slope toward
an aim point short of the threshold, heading and centreline capture by bank, then a
flare that controls the touchdown point and the sink rate.
"""

import math
from dataclasses import dataclass

from testbed.aero import alpha_for_lift_coefficient
from testbed.atmosphere import density_speed_of_sound, gravity_fps2

ALPHA_BOX_RAD = (0.0, math.radians(20.0))
BANK_BOX_RAD = (-math.radians(60.0), math.radians(60.0))


def _clip(v, lo, hi):
    return lo if v < lo else hi if v > hi else v


@dataclass
class Approach:
    """Straight-in approach guidance; distances in ft, angles in deg, times in s.

    Vertical path: a reference height h_ref(x) over the ground made of an outer glide
    slope (glide_slope_deg) and an exponential flare h = A (exp(-(x - aim)/L) - 1), L =
    flare_length_ft, that meets the runway at aim_x_ft (a little past the threshold: the
    tracking lag lands short) with the slope of touchdown_sink_fps at the current ground
    speed, tangent to the glide slope (so the path is smooth): its shallowing from about
    1,200 ft and 20,000 ft out (at 240 kt over the ground) is the pre-flare, its last
    hundred feet the flare. The
    vehicle tracks it through the climb rate h_dot_cmd = (dh_ref/dx) x_dot + (h_ref - h) /
    tau_path_s, flown as the air-path angle gamma_cmd = asin(h_dot_cmd / V) (so a wind
    does not move the touchdown point), and gamma_cmd through the lift for gamma_dot =
    (path curvature rate) + (gamma_cmd - gamma) / tau_gamma_s, inverted to alpha through
    the aero table (it flies the real C_L(alpha, M)). The long flare is also the speed
    bleed: from the glide slope's equilibrium near 250 kt to a touchdown near 200 kt. It
    does not manage energy beyond that: a start much faster than the glide's equilibrium
    touches down fast (benchmarks/approach_robustness.py).
    Lateral: centreline capture as a second-order loop on (y, y_dot) through the bank,
    |bank| <= max_bank_deg (flare_bank_deg below 50 ft, for wing-tip clearance).
    """

    vehicle_S_over_W: float  # reference area over weight (ft^2/lbf)
    alpha_bp_deg: object
    mach_bp: object
    CL: object
    runway_elevation_ft: float = 0.0
    glide_slope_deg: float = -9.0
    flare_length_ft: float = 8500.0
    aim_x_ft: float = 60.0
    touchdown_sink_fps: float = 6.0
    tau_path_s: float = 3.0
    tau_gamma_s: float = 1.2
    lateral_omega_rad_s: float = 0.15
    lateral_zeta: float = 0.9
    max_bank_deg: float = 30.0
    flare_bank_deg: float = 5.0

    @classmethod
    def for_vehicle(cls, vehicle, runway_elevation_ft=0.0, **settings):
        """An Approach for a testbed.vehicle.Vehicle."""
        return cls(vehicle.S_ft2 / vehicle.weight_lbf, vehicle.alpha_bp_deg, vehicle.mach_bp,
                   vehicle.CL, runway_elevation_ft, **settings)

    def reference_path(self, x_runway, v_h):
        """(h_ref ft, dh_ref/dx, d2h_ref/dx2 1/ft) of the reference path at x (ft) for
        ground speed v_h (ft/s)."""
        x = x_runway - self.aim_x_ft
        slope_gs = math.tan(math.radians(-self.glide_slope_deg))
        slope_td = min(self.touchdown_sink_fps / max(v_h, 1.0), 0.5 * slope_gs)
        length = self.flare_length_ft
        amplitude = slope_td * length
        x_tangent = -length * math.log(slope_gs / slope_td)
        if x >= x_tangent:
            e = math.exp(-min(x, 0.0) / length)
            return amplitude * (e - 1.0), -slope_td * e, slope_td * e / length
        h_tangent = amplitude * (slope_gs / slope_td - 1.0)
        return h_tangent + (x_tangent - x) * slope_gs, -slope_gs, 0.0

    def __call__(self, sample):
        h, x, y, v, gamma, _psi = sample.state.tolist()  # Python floats: numpy scalars make the arithmetic slow
        v_h = max(math.hypot(sample.xdot, sample.ydot), 1.0)
        h_ref, slope, curvature = self.reference_path(x, v_h)
        # The path is over the ground; gamma is air-relative: the climb rate that follows it,
        # h_dot = (dh_ref/dx) x_dot + (h_ref - h) / tau_path, flown as V sin(gamma) = h_dot
        # (the ground path's own angle taken as the air-path angle steepened the ground path
        # in a headwind: touchdowns 100 to 120 ft short at 30 ft/s, before stop 33)
        h_dot_cmd = slope * sample.xdot + (h_ref - h) / self.tau_path_s
        gamma_cmd = math.asin(_clip(h_dot_cmd / v, -0.9, 0.9))
        gamma_dot_ref = v_h * curvature / (1.0 + slope * slope)  # path curvature, feed-forward
        # Lateral: y'' = g tan(bank) for a coordinated turn.
        w, z = self.lateral_omega_rad_s, self.lateral_zeta
        h_msl = h + self.runway_elevation_ft
        g = gravity_fps2(h_msl)
        limit = math.radians(self.flare_bank_deg if h < 50.0 else self.max_bank_deg)
        bank = _clip(math.atan((-w * w * y - 2.0 * z * w * sample.ydot) / g), -limit, limit)
        # Longitudinal: lift for the commanded flight-path rate, inverted through C_L.
        rho, a = density_speed_of_sound(h_msl)
        gamma_dot = gamma_dot_ref + (gamma_cmd - gamma) / self.tau_gamma_s
        n_required = (v * gamma_dot / g + math.cos(gamma)) / math.cos(bank)
        cl = n_required * 2.0 / (rho * v * v * self.vehicle_S_over_W)
        alpha = alpha_for_lift_coefficient(cl, v / a, self.alpha_bp_deg, self.mach_bp, self.CL)
        return _clip(alpha, *ALPHA_BOX_RAD), bank


@dataclass
class Pilot:
    """A careless pilot, the stress case: alpha and bank commands drawn uniformly from the
    control box (rad) and held for random intervals, uniform in [min_hold_s, max_hold_s];
    every draw comes from `rng` (a numpy Generator), so a run is reproducible."""

    rng: object
    alpha_range_rad: tuple = ALPHA_BOX_RAD
    bank_range_rad: tuple = BANK_BOX_RAD
    min_hold_s: float = 1.0
    max_hold_s: float = 8.0
    _until_s: float = -1.0
    _command: tuple = (0.0, 0.0)

    def __call__(self, sample):
        if sample.t >= self._until_s:
            self._command = (float(self.rng.uniform(*self.alpha_range_rad)),
                             float(self.rng.uniform(*self.bank_range_rad)))
            self._until_s = sample.t + float(self.rng.uniform(self.min_hold_s, self.max_hold_s))
        return self._command


@dataclass
class Hold:
    """Constant alpha and bank commands (rad)."""

    alpha_rad: float
    bank_rad: float = 0.0

    def __call__(self, sample):
        return self.alpha_rad, self.bank_rad
