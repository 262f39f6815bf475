"""The touchdown constraints (the paper's section IV, ERRATA.md), checked on a touchdown.

Bounds in the project's units (ft, ft/s, rad); the defaults are the paper's: sink rate
at most 20 ft/s, 150 kt <= V <= 220 kt, |x| <= 100 ft, |y| <= 100 ft, |psi| <= 10 deg.
"""

import math
from dataclasses import dataclass

from testbed.units import FPS_PER_KT


@dataclass(frozen=True)
class TouchdownLimits:
    """Touchdown box: sink rate (ft/s), airspeed (ft/s), position (ft), heading (rad)."""

    max_sink_fps: float = 20.0
    min_speed_fps: float = 150.0 * FPS_PER_KT
    max_speed_fps: float = 220.0 * FPS_PER_KT
    x_half_ft: float = 100.0
    y_half_ft: float = 100.0
    psi_half_rad: float = math.radians(10.0)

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
