"""Landing constraints: the touchdown box, the flight domain, the altitude cones that
extend the touchdown limits upward, and their encodings as level-set functions.

Every function here is positive inside its set and negative outside ("safe is
positive"). Following ERRATA.md, each cone has its own slope in its own units, and every
term is divided by the half-extent of the flight domain along the variable it bounds, so
that l is dimensionless and equally well resolved along every grid axis: a margin of
0.01 is 1 % of the domain's half-width in whatever direction is closest to the edge.

- l1 (fast, (h, V, gamma)): the domain box in h, V, gamma; the sink-rate cone
  V sin(gamma) >= -(max_sink + h / sink_s); the speed cone V <= V_td_max + h / k_V
  (and V >= V_td_min - h / k_V when the touchdown minimum exceeds the domain's).
- l2 (slow, (h, x, y, psi)): the domain box in h, x, y (psi is periodic: no seam cut);
  the touchdown-box cones |x| <= x_half + k_x h, |y| <= y_half + k_y h and
  |psi| <= psi_half + k_psi h.
- l (6D): min(l1, l2).
The printed sink-rate term of the paper bounds the climb rate (ERRATA); this is the
intended sink-rate cone. With h = 0 the cones are exactly the touchdown limits.
"""

import math
from dataclasses import dataclass

import numpy as np

from testbed.units import FPS_PER_KT, RAD_PER_DEG


@dataclass(frozen=True)
class TouchdownLimits:
    """Touchdown box: sink rate (ft/s), airspeed (ft/s), position (ft), heading (rad)."""

    max_sink_fps: float = 20.0
    min_speed_fps: float = 150.0 * FPS_PER_KT
    max_speed_fps: float = 220.0 * FPS_PER_KT
    x_half_ft: float = 100.0
    y_half_ft: float = 100.0
    psi_half_rad: float = 10.0 * RAD_PER_DEG

    def check(self, td):
        """{constraint name: (value in display units, limit text, passed)} for a
        testbed.sim.Touchdown."""
        return {
            "sink rate": (f"{td.sink_rate:.1f} ft/s", f"<= {self.max_sink_fps:.0f} ft/s", td.sink_rate <= self.max_sink_fps),
            "speed": (f"{td.V / FPS_PER_KT:.1f} kt", f"{self.min_speed_fps / FPS_PER_KT:.0f}..{self.max_speed_fps / FPS_PER_KT:.0f} kt",
                      self.min_speed_fps <= td.V <= self.max_speed_fps),
            "x": (f"{td.x:.1f} ft", f"|x| <= {self.x_half_ft:.0f} ft", abs(td.x) <= self.x_half_ft),
            "y": (f"{td.y:.1f} ft", f"|y| <= {self.y_half_ft:.0f} ft", abs(td.y) <= self.y_half_ft),
            "heading": (f"{math.degrees(td.psi):.2f} deg", f"|psi| <= {math.degrees(self.psi_half_rad):.0f} deg",
                        abs(td.psi) <= self.psi_half_rad),
            "first contact": (td.first_contact, "main gear", td.first_contact == "main"),
        }


@dataclass(frozen=True)
class FlightDomain:
    """The admissible flight domain (ft, ft/s, rad) and the control box (rad). The floor
    is the runway, h = 0. Defaults are the paper's."""

    max_altitude_ft: float = 35000.0
    min_x_ft: float = -10000.0
    max_x_ft: float = 10000.0
    max_abs_y_ft: float = 10000.0
    min_speed_fps: float = 150.0 * FPS_PER_KT
    max_speed_fps: float = 300.0 * FPS_PER_KT
    min_gamma_rad: float = -60.0 * RAD_PER_DEG
    max_gamma_rad: float = 60.0 * RAD_PER_DEG
    min_alpha_rad: float = 0.0
    max_alpha_rad: float = 20.0 * RAD_PER_DEG
    max_bank_rad: float = 60.0 * RAD_PER_DEG

    def why_outside(self, state):
        """Why the state (h, x, y, V, gamma, psi) is outside the flight domain (a reason
        text: stall, speed, ceiling, x, y or gamma limit, or a NaN among them), or "" inside;
        the floor is the touchdown's, not checked here. Checked at every step of a flight: the text is only
        formatted for a state that is out."""
        h, x, y, v, gamma, _psi = state
        if (self.min_speed_fps <= v <= self.max_speed_fps and h <= self.max_altitude_ft
                and self.min_x_ft <= x <= self.max_x_ft and abs(y) <= self.max_abs_y_ft
                and self.min_gamma_rad <= gamma <= self.max_gamma_rad):
            return ""
        kt, deg = FPS_PER_KT, math.degrees
        if v < self.min_speed_fps:
            return f"stall: V = {v / kt:.1f} kt below {self.min_speed_fps / kt:.0f} kt"
        checks = ((v > self.max_speed_fps, f"V = {v / kt:.1f} kt above {self.max_speed_fps / kt:.0f} kt"),
                  (h > self.max_altitude_ft, f"h = {h:.0f} ft above {self.max_altitude_ft:.0f} ft"),
                  (x < self.min_x_ft, f"x = {x:.0f} ft below {self.min_x_ft:.0f} ft"),
                  (x > self.max_x_ft, f"x = {x:.0f} ft above {self.max_x_ft:.0f} ft"),
                  (abs(y) > self.max_abs_y_ft, f"|y| = {abs(y):.0f} ft above {self.max_abs_y_ft:.0f} ft"),
                  (gamma < self.min_gamma_rad, f"gamma = {deg(gamma):.1f} deg below {deg(self.min_gamma_rad):.0f} deg"),
                  (gamma > self.max_gamma_rad, f"gamma = {deg(gamma):.1f} deg above {deg(self.max_gamma_rad):.0f} deg"))
        return "left the flight domain: " + next((text for bad, text in checks if bad), "a non-finite state")

    def scales(self):
        """Half-extent of the domain along (h, x, y, V, gamma, psi): the divisors that make
        every term of l dimensionless (ft, ft, ft, ft/s, rad, rad)."""
        return (0.5 * self.max_altitude_ft, 0.5 * (self.max_x_ft - self.min_x_ft), self.max_abs_y_ft,
                0.5 * (self.max_speed_fps - self.min_speed_fps),
                0.5 * (self.max_gamma_rad - self.min_gamma_rad), math.pi)


@dataclass(frozen=True)
class Cones:
    """Slopes of the cones that widen the touchdown limits with height h (ft):
    sink <= max_sink + h / sink_s (s); V <= V_td_max + h / speed_ft_per_fps (ft per ft/s);
    |x| <= x_half + x_ft_per_ft h; |y| <= y_half + y_ft_per_ft h;
    |psi| <= psi_half + heading_rad_per_ft h."""

    sink_s: float = 5.0
    speed_ft_per_fps: float = 50.0 / FPS_PER_KT
    x_ft_per_ft: float = 6.0
    y_ft_per_ft: float = 3.0
    heading_rad_per_ft: float = 0.05 * RAD_PER_DEG


def wrap_angle(a):
    """Wrap angles (rad, scalar or array) to [-pi, pi)."""
    return np.mod(np.asarray(a) + np.pi, 2.0 * np.pi) - np.pi


def l_fast(h, V, gamma, domain, touchdown, cones):
    """l1 on arrays (broadcast) of h (ft), V (ft/s), gamma (rad): positive inside."""
    sh, _sx, _sy, sv, sg, _sp = domain.scales()
    h, V, gamma = np.broadcast_arrays(np.asarray(h, float), np.asarray(V, float), np.asarray(gamma, float))
    terms = [h / sh, (domain.max_altitude_ft - h) / sh,
             (V - domain.min_speed_fps) / sv, (domain.max_speed_fps - V) / sv,
             (gamma - domain.min_gamma_rad) / sg, (domain.max_gamma_rad - gamma) / sg,
             (V * np.sin(gamma) + touchdown.max_sink_fps + h / cones.sink_s) / sv,
             (touchdown.max_speed_fps + h / cones.speed_ft_per_fps - V) / sv]
    if touchdown.min_speed_fps > domain.min_speed_fps:
        terms.append((V - touchdown.min_speed_fps + h / cones.speed_ft_per_fps) / sv)
    return np.minimum.reduce(terms)


def l_slow(h, x, y, psi, domain, touchdown, cones):
    """l2 on arrays (broadcast) of h, x, y (ft) and psi (rad): positive inside."""
    sh, sx, sy, _sv, _sg, sp = domain.scales()
    h, x, y, psi = np.broadcast_arrays(*(np.asarray(a, float) for a in (h, x, y, psi)))
    hp = np.maximum(h, 0.0)
    return np.minimum.reduce([
        h / sh, (domain.max_altitude_ft - h) / sh,
        (x - domain.min_x_ft) / sx, (domain.max_x_ft - x) / sx,
        (domain.max_abs_y_ft - np.abs(y)) / sy,
        (touchdown.x_half_ft + cones.x_ft_per_ft * hp - np.abs(x)) / sx,
        (touchdown.y_half_ft + cones.y_ft_per_ft * hp - np.abs(y)) / sy,
        (touchdown.psi_half_rad + cones.heading_rad_per_ft * hp - np.abs(wrap_angle(psi))) / sp])


def l_full(states, domain, touchdown, cones):
    """l on states (..., 6) = (h, x, y, V, gamma, psi): min(l1, l2), positive inside."""
    s = np.asarray(states, float)
    h, x, y, V, gamma, psi = (s[..., i] for i in range(6))
    return np.minimum(l_fast(h, V, gamma, domain, touchdown, cones),
                      l_slow(h, x, y, psi, domain, touchdown, cones))
