"""The level-set encodings of the landing constraints: signs, cones, periodic heading."""

import math

import numpy as np
import pytest

from testbed.constraints import Cones, FlightDomain, TouchdownLimits, l_fast, l_full, l_slow
from testbed.units import FPS_PER_KT

D, T, C = FlightDomain(), TouchdownLimits(), Cones()
KT = FPS_PER_KT


def test_gentle_touchdown_state_is_inside_and_each_violation_is_outside():
    # 5 ft above the runway (h = 0 is the floor, where l = 0).
    good = np.array([5.0, 0.0, 0.0, 180 * KT, math.asin(-10.0 / (180 * KT)), 0.0])
    assert l_full(good, D, T, C) > 0.0
    for i, value in [(1, 150.0), (2, -150.0), (3, 230 * KT), (4, math.asin(-25.0 / (180 * KT))),
                     (5, math.radians(12.0)), (3, 140 * KT)]:
        bad = good.copy()
        bad[i] = value
        assert l_full(bad, D, T, C) < 0.0, (i, value)


def test_cones_widen_the_limits_with_height():
    h = np.array([1.0, 100.0, 1000.0])
    x_edge = T.x_half_ft + C.x_ft_per_ft * h
    inside = l_slow(h, x_edge - 1.0, 0.0, 0.0, D, T, C)
    outside = l_slow(h, x_edge + 1.0, 0.0, 0.0, D, T, C)
    assert np.all(inside > 0) and np.all(outside < 0)
    sink_edge = T.max_sink_fps + h / C.sink_s
    v = 180 * KT
    assert np.all(l_fast(h, v, np.arcsin(-(sink_edge - 0.5) / v), D, T, C) > 0)
    assert np.all(l_fast(h, v, np.arcsin(-(sink_edge + 0.5) / v), D, T, C) < 0)


def test_heading_is_periodic_and_the_seam_does_not_cut():
    h = 10000.0  # the heading cone is vacuous this high
    a = l_slow(h, -5000.0, 0.0, math.pi - 1e-6, D, T, C)
    b = l_slow(h, -5000.0, 0.0, -math.pi + 1e-6, D, T, C)
    assert a == pytest.approx(b, abs=1e-9) and a > 0
    assert l_slow(0.0, 0.0, 0.0, 2 * math.pi + 0.05, D, T, C) == pytest.approx(l_slow(0.0, 0.0, 0.0, 0.05, D, T, C))


def test_terms_are_dimensionless_and_comparable():
    # A state 1 % of the half-extent inside the nearest edge, along each axis in turn,
    # has l = 0.01, whatever the unit of that axis.
    sh, sx, sy, sv, sg, _ = D.scales()
    center = np.array([5000.0, -5000.0, 0.0, 225 * KT, -0.2, 0.0])
    for axis, value in [(0, D.max_altitude_ft - 0.01 * sh), (1, D.min_x_ft + 0.01 * sx),
                        (2, D.max_abs_y_ft - 0.01 * sy), (3, D.max_speed_fps - 0.01 * sv),
                        (4, D.min_gamma_rad + 0.01 * sg)]:
        s = center.copy()
        s[axis] = value
        if axis == 0:
            s[1] = 0.0  # stay inside the x cone near the ceiling
        assert l_full(s, D, T, C) == pytest.approx(0.01, rel=1e-9), axis
