"""Wind profiles: the table, its bound, and seeded random profiles drawn from it."""

import math

import numpy as np
import pytest

from testbed.errors import InputError
from testbed.winds import COLUMNS, WindProfile, load_profile, sample_profile, wind_bound

PROFILE = load_profile()
HEADER = ",".join(COLUMNS)


def test_default_table_interpolates_linearly_and_clamps():
    p = PROFILE
    h0, h1 = p.altitude_ft[3], p.altitude_ft[4]
    mid = p.mean(0.5 * (h0 + h1))
    assert mid[0] == pytest.approx(0.5 * (p.mean_wx_fps[3] + p.mean_wx_fps[4]))
    assert mid[1] == pytest.approx(0.5 * (p.mean_wy_fps[3] + p.mean_wy_fps[4]))
    assert p.sigma(-500.0) == (p.sigma_wx_fps[0], p.sigma_wy_fps[0])
    assert p.mean(1e6) == (p.mean_wx_fps[-1], p.mean_wy_fps[-1])
    lo_x, hi_x, lo_y, hi_y = p.bound(h1, k=2.0)
    assert (lo_x, hi_x) == (p.mean_wx_fps[4] - 2 * p.sigma_wx_fps[4],
                            p.mean_wx_fps[4] + 2 * p.sigma_wx_fps[4])
    assert (lo_y, hi_y) == (p.mean_wy_fps[4] - 2 * p.sigma_wy_fps[4],
                            p.mean_wy_fps[4] + 2 * p.sigma_wy_fps[4])


def test_compiled_bound_equals_python_bound():
    for k in (1.0, 2.0, 3.0):
        altitudes, bounds = PROFILE.bound_table(k)
        for h in np.linspace(-2000.0, 40000.0, 211):
            np.testing.assert_allclose(wind_bound(altitudes, bounds, h), PROFILE.bound(h, k),
                                       rtol=0, atol=1e-12)


def test_sampling_is_reproducible_from_the_seed():
    a, b, c = (sample_profile(PROFILE, seed) for seed in (11, 11, 12))
    np.testing.assert_array_equal(a.wx_fps, b.wx_fps)
    np.testing.assert_array_equal(a.wy_fps, b.wy_fps)
    assert not np.allclose(a.wx_fps, c.wx_fps) and not np.allclose(a.wy_fps, c.wy_fps)
    rng = np.random.default_rng(11)
    np.testing.assert_array_equal(sample_profile(PROFILE, rng).wx_fps, a.wx_fps)
    assert not np.allclose(sample_profile(PROFILE, rng).wx_fps, a.wx_fps)  # state advanced


@pytest.mark.parametrize("k", [1.0, 2.0])
def test_clipped_profiles_stay_inside_the_bound_everywhere(k):
    h = np.linspace(-3000.0, 40000.0, 8601)          # 5 ft steps, beyond both table ends
    lo_x, hi_x, lo_y, hi_y = PROFILE.bound(h, k)
    touched = 0
    for seed in range(100):
        w = sample_profile(PROFILE, seed, clip=True, k=k)
        wx, wy = w(h)
        assert np.all(wx >= lo_x - 1e-9) and np.all(wx <= hi_x + 1e-9), seed
        assert np.all(wy >= lo_y - 1e-9) and np.all(wy <= hi_y + 1e-9), seed
        touched += np.any(np.isclose(w.wx_fps, PROFILE.bound(w.altitude_ft, k)[1]))
    assert touched > 10   # clipping really happened, the test is not vacuous


def test_unclipped_profiles_have_the_tables_spread_and_correlation():
    """Tolerances are 5 standard errors of N independent draws: sigma/sqrt(N) for a mean,
    sigma/sqrt(2N) for a standard deviation (Gaussian), (1 - r^2)/sqrt(N) for a
    correlation r; each check fails by chance with probability below 1e-6."""
    n, length = 3000, 2000.0
    h = np.array([0.0, 500.0, 4500.0, 17000.0, 33000.0])
    samples = [sample_profile(PROFILE, seed, clip=False, correlation_length_ft=length)
               for seed in range(n)]
    wx = np.array([s(h)[0] for s in samples])
    wy = np.array([s(h)[1] for s in samples])
    (mx, my), (sx, sy) = PROFILE.mean(h), PROFILE.sigma(h)
    for w, m, s in ((wx, mx, sx), (wy, my, sy)):
        assert np.all(np.abs(w.mean(axis=0) - m) < 5 * s / math.sqrt(n))
        assert np.all(np.abs(w.std(axis=0, ddof=1) / s - 1) < 5 / math.sqrt(2 * n))
    # correlation over one correlation length is exp(-1/2) for the squared-exponential
    h0 = 8000.0
    z0 = np.array([(s(h0)[0] - PROFILE.mean(h0)[0]) / PROFILE.sigma(h0)[0] for s in samples])
    z1 = np.array([(s(h0 + length)[0] - PROFILE.mean(h0 + length)[0])
                   / PROFILE.sigma(h0 + length)[0] for s in samples])
    r = math.exp(-0.5)
    assert abs(np.corrcoef(z0, z1)[0, 1] - r) < 5 * (1 - r * r) / math.sqrt(n)
    # W_x and W_y are independent
    assert abs(np.corrcoef(wx[:, 2], wy[:, 2])[0, 1]) < 5 / math.sqrt(n)


def test_profiles_are_smooth_in_altitude():
    w = sample_profile(PROFILE, 3, clip=False, correlation_length_ft=2000.0)
    h = np.linspace(0.0, 35000.0, 3501)
    wx = w(h)[0]
    # 10 ft steps change the wind by a small fraction of sigma (about 10 ft / 2000 ft of it,
    # plus the mean's own gradient); an uncorrelated profile would change by about sigma
    assert np.abs(np.diff(wx)).max() < 0.1 * PROFILE.sigma_wx_fps.min()


def test_correlation_length_is_checked():
    with pytest.raises(ValueError, match="correlation_length_ft must be positive"):
        sample_profile(PROFILE, 0, correlation_length_ft=0.0)
    with pytest.raises(ValueError, match="too short"):
        sample_profile(PROFILE, 0, correlation_length_ft=10.0)


def _write(tmp_path, text):
    path = tmp_path / "winds.csv"
    path.write_text(text)
    return path


GOOD_ROWS = "0,-8,5,5,5\n1000,-12,7,6,6\n"
BAD_CSVS = [
    ("altitude_ft,mean_wx_fps,mean_wy_fps,sigma_wx_fps\n0,-8,5,5\n1000,-12,7,6\n",
     r"missing \['sigma_wy_fps'\]"),
    (HEADER + ",gust_fps\n0,-8,5,5,5,1\n1000,-12,7,6,6,1\n", r"unexpected \['gust_fps'\]"),
    (HEADER + "\n0,-8,5,5,5\n1000,-12,seven,6,6\n", r"line 3, column mean_wy_fps: 'seven'"),
    (HEADER + "\n0,-8,5,5,5\n1000,-12,7,-6,6\n", r"column sigma_wx_fps, data row 2: -6.0"),
    (HEADER + "\n0,-8,5,5,5\n1000,-12,7,6,6\n1000,-12,7,6,6\n",
     r"column altitude_ft, data row 3: 1000.0 after 1000.0"),
    (HEADER + "\n0,-8,5,5,5\n", r"at least 2 rows, found 1"),
    (HEADER + "\n0,-8,5,5,5\n1000,-12,7,6\n", r"line 3: 4 fields, expected 5"),
    (HEADER + "\n0,-8,5,5,nan\n1000,-12,7,6,6\n", r"column sigma_wy_fps, data row 1: nan"),
    (HEADER + "\n0,-8,5,5,5\n1000,-12,7,6,1e308\n", r"column sigma_wy_fps, data row 2: 1e\+308, expected at most 500 ft/s"),
    (HEADER + "\n0,-800,5,5,5\n1000,-12,7,6,6\n", r"column mean_wx_fps, data row 1: -800.0, expected at most 500 ft/s"),
    ("", r"must have exactly the columns"),
]


@pytest.mark.parametrize("text,message", BAD_CSVS)
def test_bad_csvs_name_the_file_and_the_fault(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(InputError, match=message) as info:
        load_profile(path)
    assert str(path) in str(info.value)


def test_user_csv_in_any_column_order(tmp_path):
    path = _write(tmp_path, "sigma_wy_fps,sigma_wx_fps,mean_wy_fps,mean_wx_fps,altitude_ft\n"
                            "5,4,3,2,0\n7,6,5,4,1000\n")
    p = load_profile(path)
    assert isinstance(p, WindProfile) and p.source == str(path)
    np.testing.assert_array_equal(p.altitude_ft, [0.0, 1000.0])
    assert p.bound(500.0) == (3.0 - 10.0, 3.0 + 10.0, 4.0 - 12.0, 4.0 + 12.0)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="nope.csv: cannot read"):
        load_profile(tmp_path / "nope.csv")
