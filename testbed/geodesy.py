"""The runway frame and its link to JSBSim's geodetic coordinates.

Runway frame (see README, "Units and frames"): origin at the runway threshold, x along
the centreline in the landing direction, y to the right, h up (height above the runway
elevation). Headings are measured from +x towards +y, so psi = true heading - runway
heading.

(x, y) of a point are the east/north coordinates, rotated to the runway heading, of the
point's foot on the ellipsoid surface at the runway elevation, in the local tangent plane
at the threshold (WGS84, exact ECEF arithmetic); h is geodetic altitude minus the runway
elevation. Over the +/-10,000 ft domain the frame differs from a flat earth by less than
2.4 ft of drop and 1e-4 rad of meridian convergence, both far below what the envelope
resolves. Scalar code on purpose: it runs once per simulation step.
"""

import math
from dataclasses import dataclass

WGS84_A_FT = 6378137.0 / 0.3048
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)


@dataclass(frozen=True)
class Runway:
    """A runway threshold: geodetic latitude and longitude (deg), elevation above the
    ellipsoid (ft) and true heading of the landing direction (deg)."""

    latitude_deg: float = 28.6150
    longitude_deg: float = -80.6945
    elevation_ft: float = 10.0
    heading_deg: float = 150.0

    def __post_init__(self):
        if not -89.0 <= self.latitude_deg <= 89.0:
            raise ValueError(f"runway latitude_deg must be within [-89, 89], got {self.latitude_deg}")
        if not -180.0 <= self.longitude_deg <= 360.0:
            raise ValueError(f"runway longitude_deg must be within [-180, 360], got {self.longitude_deg}")
        if not -1500.0 <= self.elevation_ft <= 15000.0:
            raise ValueError(f"runway elevation_ft must be within [-1500, 15000], got {self.elevation_ft}")
        for name in ("latitude_deg", "longitude_deg", "elevation_ft", "heading_deg"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"runway {name} must be finite, got {getattr(self, name)}")


def geodetic_to_ecef(lat_rad, lon_rad, alt_ft):
    """WGS84 geodetic (rad, rad, ft above the ellipsoid) to ECEF (ft)."""
    s, c = math.sin(lat_rad), math.cos(lat_rad)
    n = WGS84_A_FT / math.sqrt(1.0 - WGS84_E2 * s * s)
    return ((n + alt_ft) * c * math.cos(lon_rad), (n + alt_ft) * c * math.sin(lon_rad),
            (n * (1.0 - WGS84_E2) + alt_ft) * s)


class RunwayFrame:
    """Converts between geodetic coordinates, NED vectors and the runway frame."""

    def __init__(self, runway: Runway):
        self.runway = runway
        self.lat0 = math.radians(runway.latitude_deg)
        self.lon0 = math.radians(runway.longitude_deg)
        self.elevation_ft = runway.elevation_ft
        hdg = math.radians(runway.heading_deg)
        self.cos_h, self.sin_h = math.cos(hdg), math.sin(hdg)
        self.heading_rad = hdg
        self.origin = geodetic_to_ecef(self.lat0, self.lon0, self.elevation_ft)
        sl, cl = math.sin(self.lat0), math.cos(self.lat0)
        so, co = math.sin(self.lon0), math.cos(self.lon0)
        self.east = (-so, co, 0.0)
        self.north = (-sl * co, -sl * so, cl)
        # Radii of curvature at the threshold (ft per rad), for the inverse's first guess.
        w = math.sqrt(1.0 - WGS84_E2 * sl * sl)
        self.r_meridian = WGS84_A_FT * (1.0 - WGS84_E2) / w**3 + self.elevation_ft
        self.r_normal = WGS84_A_FT / w + self.elevation_ft

    def ned_to_runway(self, north, east):
        """Rotate a horizontal NED vector (any unit) into runway axes (x, y)."""
        return north * self.cos_h + east * self.sin_h, -north * self.sin_h + east * self.cos_h

    def runway_to_ned(self, x, y):
        """Rotate a horizontal runway-axes vector (x, y) into NED (north, east)."""
        return x * self.cos_h - y * self.sin_h, x * self.sin_h + y * self.cos_h

    def position(self, lat_rad, lon_rad, alt_ft):
        """Geodetic position to runway coordinates (x, y, h) in ft."""
        px, py, pz = geodetic_to_ecef(lat_rad, lon_rad, self.elevation_ft)
        dx, dy, dz = px - self.origin[0], py - self.origin[1], pz - self.origin[2]
        e = dx * self.east[0] + dy * self.east[1]
        n = dx * self.north[0] + dy * self.north[1] + dz * self.north[2]
        x, y = self.ned_to_runway(n, e)
        return x, y, alt_ft - self.elevation_ft

    def geodetic(self, x, y, h):
        """Runway coordinates (ft) to geodetic (lat rad, lon rad, alt ft): the exact
        inverse of `position`, by Newton steps on the local radii (converges to well
        under a micro-foot in three steps over the domain)."""
        n, e = self.runway_to_ned(x, y)
        lat = self.lat0 + n / self.r_meridian
        lon = self.lon0 + e / (self.r_normal * math.cos(self.lat0))
        for _ in range(4):
            xi, yi, _h = self.position(lat, lon, self.elevation_ft)
            ni, ei = self.runway_to_ned(xi, yi)
            lat += (n - ni) / self.r_meridian
            lon += (e - ei) / (self.r_normal * math.cos(lat))
        return lat, lon, self.elevation_ft + h
