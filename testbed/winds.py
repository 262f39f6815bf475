"""Horizontal wind: the statistical profile (mean and standard deviation against
altitude), its bound mean +/- k sigma, and seeded random profiles drawn from it.

Winds are in ft/s in the runway frame (W_x along the runway in the landing direction,
negative is a headwind; W_y to the right), the direction the air moves towards. Altitude
is the height above the runway (ft), the envelope's h. Between table rows everything is
linear in altitude; outside the table it holds the edge row's values.
"""

import csv
import io
import math
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numba as nb
import numpy as np

from testbed.aero import interp1
from testbed.errors import InputError

COLUMNS = ("altitude_ft", "mean_wx_fps", "mean_wy_fps", "sigma_wx_fps", "sigma_wy_fps")
DEFAULT_CORRELATION_LENGTH_FT = 2000.0
_MAX_GRID_POINTS = 2001
# Table altitudes (ft above the runway) accepted: scenarios reach 60,000 ft, and a wider
# table would need more than _MAX_GRID_POINTS sampling nodes at the default correlation length.
ALTITUDE_RANGE_FT = (-1000.0, 100000.0)
# Mean winds and sigmas accepted (ft/s, magnitude): jet-stream cores reach about 340 ft/s
# (200 kt); beyond this a table is in the wrong unit (a fuzzed table with sigmas near
# 1e308 overflowed the bound's mean +/- k sigma to inf, unreported).
WIND_LIMIT_FPS = 500.0


@dataclass(frozen=True, eq=False)
class WindProfile:
    """Mean and standard deviation (ft/s) of W_x and W_y at altitude_ft breakpoints
    (strictly increasing, at least 2). source names where the numbers came from."""

    altitude_ft: np.ndarray
    mean_wx_fps: np.ndarray
    mean_wy_fps: np.ndarray
    sigma_wx_fps: np.ndarray
    sigma_wy_fps: np.ndarray
    source: str = "<arrays>"

    def __post_init__(self):
        for name in COLUMNS:
            array = np.array(getattr(self, name), dtype=np.float64)
            array.flags.writeable = False
            object.__setattr__(self, name, array)
        h = self.altitude_ft
        if h.ndim != 1 or h.size < 2:
            raise InputError(f"{self.source}: needs at least 2 rows, found {h.size}")
        for name in COLUMNS:
            column = getattr(self, name)
            if column.shape != h.shape:
                raise InputError(f"{self.source}: column {name} has {column.size} values, "
                                 f"expected {h.size}")
            bad = np.flatnonzero(~np.isfinite(column))
            if bad.size:
                raise InputError(f"{self.source}: column {name}, data row {bad[0] + 1}: "
                                 f"{column[bad[0]]} is not a finite number")
            too_strong = np.flatnonzero(np.abs(column) > WIND_LIMIT_FPS) if name != "altitude_ft" else []
            if len(too_strong):
                raise InputError(f"{self.source}: column {name}, data row {too_strong[0] + 1}: "
                                 f"{column[too_strong[0]]}, expected at most {WIND_LIMIT_FPS:g} ft/s "
                                 "in magnitude (a wind in ft/s)")
        for name in ("sigma_wx_fps", "sigma_wy_fps"):
            bad = np.flatnonzero(getattr(self, name) < 0.0)
            if bad.size:
                raise InputError(f"{self.source}: column {name}, data row {bad[0] + 1}: "
                                 f"{getattr(self, name)[bad[0]]}, expected sigma >= 0")
        bad = np.flatnonzero((h < ALTITUDE_RANGE_FT[0]) | (h > ALTITUDE_RANGE_FT[1]))
        if bad.size:
            raise InputError(f"{self.source}: column altitude_ft, data row {bad[0] + 1}: {h[bad[0]]}, "
                             f"expected a height above the runway in [{ALTITUDE_RANGE_FT[0]:g}, "
                             f"{ALTITUDE_RANGE_FT[1]:g}] ft")
        bad = np.flatnonzero(np.diff(h) <= 0.0)
        if bad.size:
            raise InputError(f"{self.source}: column altitude_ft, data row {bad[0] + 2}: "
                             f"{h[bad[0] + 1]} after {h[bad[0]]}, expected strictly "
                             "increasing altitudes")

    def mean(self, h_ft):
        """(mean W_x, mean W_y) in ft/s at h_ft (scalar or array)."""
        return (np.interp(h_ft, self.altitude_ft, self.mean_wx_fps),
                np.interp(h_ft, self.altitude_ft, self.mean_wy_fps))

    def sigma(self, h_ft):
        """(sigma W_x, sigma W_y) in ft/s at h_ft (scalar or array)."""
        return (np.interp(h_ft, self.altitude_ft, self.sigma_wx_fps),
                np.interp(h_ft, self.altitude_ft, self.sigma_wy_fps))

    def bound(self, h_ft, k=2.0):
        """(wx_lo, wx_hi, wy_lo, wy_hi) = mean -/+ k sigma in ft/s at h_ft."""
        (mx, my), (sx, sy) = self.mean(h_ft), self.sigma(h_ft)
        return mx - k * sx, mx + k * sx, my - k * sy, my + k * sy

    def bound_table(self, k=2.0):
        """(altitude_ft (n,), bounds (4, n)) with rows wx_lo, wx_hi, wy_lo, wy_hi at the
        table altitudes: the array form `wind_bound` reads inside compiled kernels."""
        return self.altitude_ft.copy(), np.array(self.bound(self.altitude_ft, k))


def load_profile(path=None) -> WindProfile:
    """A WindProfile from a CSV with exactly the columns COLUMNS (any order); the
    package's default profile when path is None."""
    if path is None:
        resource = resources.files("testbed") / "data" / "winds_default.csv"
        return _parse_csv(resource.read_text(), str(resource))
    try:
        with open(path, newline="", encoding="utf-8") as f:
            text = f.read()
    except OSError as exc:
        raise InputError(f"{path}: cannot read the wind profile ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: the wind profile is not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    return _parse_csv(text, str(path))


def _parse_csv(text, source) -> WindProfile:
    reader = csv.reader(io.StringIO(text))
    try:
        return _parse_rows(reader, source)
    except csv.Error as exc:  # e.g. a stray carriage return inside a field
        raise InputError(f"{source}, line {reader.line_num}: not a CSV row ({exc})") from None


def _parse_rows(reader, source) -> WindProfile:
    header = [name.strip() for name in next(reader, [])]
    missing = [c for c in COLUMNS if c not in header]
    extra = [c for c in header if c not in COLUMNS]
    if missing or extra or len(header) != len(COLUMNS):
        raise InputError(f"{source}: header {header} must have exactly the columns "
                         f"{list(COLUMNS)} (missing {missing}, unexpected {extra})")
    values = {name: [] for name in COLUMNS}
    for line, row in enumerate(reader, start=2):
        if not any(cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise InputError(f"{source}, line {line}: {len(row)} fields, expected "
                             f"{len(header)}")
        for name, cell in zip(header, row):
            try:
                values[name].append(float(cell))
            except ValueError:
                raise InputError(f"{source}, line {line}, column {name}: {cell.strip()!r} "
                                 "is not a number") from None
    return WindProfile(**values, source=source)


@nb.njit(cache=True)
def wind_bound(altitude_ft, bounds, h_ft):
    """(wx_lo, wx_hi, wy_lo, wy_hi) in ft/s at h_ft from a `bound_table`, linear in
    altitude and clamped outside it."""
    return (interp1(altitude_ft, bounds[0], h_ft), interp1(altitude_ft, bounds[1], h_ft),
            interp1(altitude_ft, bounds[2], h_ft), interp1(altitude_ft, bounds[3], h_ft))


@dataclass(frozen=True, eq=False)
class SampledWind:
    """One random wind profile: W_x, W_y (ft/s) at altitude_ft nodes, linear between
    them and held outside. Call it with an altitude (ft, scalar or array)."""

    altitude_ft: np.ndarray
    wx_fps: np.ndarray
    wy_fps: np.ndarray

    def __call__(self, h_ft):
        """(W_x, W_y) in ft/s at h_ft."""
        return (np.interp(h_ft, self.altitude_ft, self.wx_fps),
                np.interp(h_ft, self.altitude_ft, self.wy_fps))


def sample_profile(profile, rng_or_seed, clip=True, k=2.0,
                   correlation_length_ft=DEFAULT_CORRELATION_LENGTH_FT) -> SampledWind:
    """A random profile W = mean(h) + sigma(h) z(h) for each component, where z is a
    stationary Gaussian process in altitude with unit variance and squared-exponential
    correlation exp(-dh^2 / (2 l^2)), l = correlation_length_ft; W_x and W_y are
    independent. z is drawn on nodes spaced l/10 apart (plus the table altitudes) over the
    table's altitude range; with clip, each node is clipped to mean +/- k sigma, so the
    whole profile stays inside `profile.bound(h, k)` (which is linear between the nodes).
    rng_or_seed: a numpy Generator or a seed for one."""
    if not correlation_length_ft > 0.0:
        raise ValueError(f"correlation_length_ft must be positive, got {correlation_length_ft}")
    rng = np.random.default_rng(rng_or_seed)
    nodes, factor = _gp_factor(tuple(profile.altitude_ft), float(correlation_length_ft))
    z = factor @ rng.standard_normal((nodes.size, 2))
    (mx, my), (sx, sy) = profile.mean(nodes), profile.sigma(nodes)
    wx, wy = mx + sx * z[:, 0], my + sy * z[:, 1]
    if clip:
        wx = np.clip(wx, mx - k * sx, mx + k * sx)
        wy = np.clip(wy, my - k * sy, my + k * sy)
    return SampledWind(nodes, wx, wy)


@lru_cache(maxsize=16)
def _gp_factor(breakpoints, length_ft):
    """Altitude nodes and a matrix F with F F^T the correlation matrix on them (from its
    eigendecomposition, which stays well defined where the smooth kernel is singular)."""
    lo, hi = breakpoints[0], breakpoints[-1]
    n = math.ceil((hi - lo) / (length_ft / 10.0)) + 1
    if n > _MAX_GRID_POINTS:
        raise ValueError(f"correlation_length_ft={length_ft} is too short for a "
                         f"{hi - lo} ft table: {n} nodes, at most {_MAX_GRID_POINTS}")
    nodes = np.union1d(np.linspace(lo, hi, n), breakpoints)
    corr = np.exp(-0.5 * ((nodes[:, None] - nodes[None, :]) / length_ft) ** 2)
    w, v = np.linalg.eigh(corr)
    return nodes, v * np.sqrt(np.clip(w, 0.0, None))
