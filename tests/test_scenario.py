"""Scenario files: validated on load, errors name the file, the key and what was expected."""

import math

import pytest

from testbed import scenario
from testbed.errors import InputError
from testbed.units import FPS_PER_KT


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_defaults_are_the_papers_numbers(tmp_path):
    s = scenario.load(_write(tmp_path, 'name = "t"\n'))
    assert s.name == "t"
    assert s.domain.max_altitude_ft == 35000.0
    assert s.domain.min_speed_fps == pytest.approx(150 * FPS_PER_KT)
    assert s.domain.max_speed_fps == pytest.approx(300 * FPS_PER_KT)
    assert s.touchdown.max_sink_fps == 20.0
    assert s.touchdown.max_speed_fps == pytest.approx(220 * FPS_PER_KT)
    assert s.touchdown.psi_half_rad == pytest.approx(math.radians(10.0))
    assert s.domain.max_alpha_rad == pytest.approx(math.radians(20.0))
    assert s.domain.max_bank_rad == pytest.approx(math.radians(60.0))
    assert s.vehicle_xml.name == "rlv.xml" and s.vehicle_xml.is_file()
    assert s.wind_profile == "default" and s.wind_bound_sigmas == 2.0


GAMMA_TOP, LOOK, LONG, HEAD = (scenario.ENERGY_GAMMA_STATE_BELOW_FT, scenario.ENERGY_LOOK_AHEAD_S,
                               scenario.ENERGY_LONG_MARGIN_FT, scenario.ENERGY_HEADING_MARGIN_DEG)


@pytest.mark.parametrize("text, energy, gamma_top_ft, look_ahead_s, long_ft, heading_deg", [
    ('name = "t"\n', True, GAMMA_TOP, LOOK, LONG, HEAD),
    ("[envelope]\nformulation = 'paper'\n", False, 0.0, 0.0, 0.0, 0.0),
    ("[envelope]\nslow_speed_axis = false\n", False, 0.0, 0.0, 0.0, 0.0),
    ("[envelope]\ngamma_state_below_ft = 0.0\n[controller]\nlook_ahead_s = 1.5\n", True, 0.0, 1.5, LONG, HEAD),
    ("[envelope]\nslow_speed_axis = false\n[controller]\nlook_ahead_s = 2.0\n", False, 0.0, 2.0, 0.0, 0.0),
    ("[envelope]\nlong_margin_ft = 0.0\nheading_margin_deg = 1.0\n", True, GAMMA_TOP, LOOK, 0.0, 1.0),
    ("[envelope]\nslow_speed_axis = false\nlong_margin_ft = 40.0\n", False, 0.0, 0.0, 40.0, 0.0),
])
def test_a_reach_avoid_scenario_defaults_to_the_energy_aware_envelope_and_its_look_ahead(tmp_path, text, energy,
                                                                                        gamma_top_ft, look_ahead_s,
                                                                                        long_ft, heading_deg):
    """The keys left out follow the formulation (scenario.ENERGY_GAMMA_STATE_BELOW_FT):
    reach-avoid gets the configuration the campaigns measured best, the paper formulation
    and a V-free slow problem the plain one; a key given is kept."""
    s = scenario.load(_write(tmp_path, text))
    assert s.envelope["slow_speed_axis"] is energy
    assert s.envelope["gamma_state_below_ft"] == gamma_top_ft
    assert s.raw["controller"]["look_ahead_s"] == look_ahead_s
    assert s.envelope["long_margin_ft"] == long_ft
    assert s.envelope["heading_margin_deg"] == heading_deg
    assert min(GAMMA_TOP, LOOK, LONG, HEAD) > 0.0


def test_the_shipped_energy_aware_scenarios_write_what_the_defaults_give(tmp_path):
    """quickstart.toml spells out the keys the defaults now give: without them it is the
    same scenario (the same envelope key, the same controller)."""
    text = (scenario.PROJECT_ROOT / "scenarios" / "quickstart.toml").read_text()
    bare = "\n".join(line for line in text.splitlines()
                     if not line.startswith(("slow_speed_axis", "gamma_state_below_ft", "look_ahead_s",
                                             "long_margin_ft", "heading_margin_deg")))
    assert bare != text
    full = scenario.load(_write(tmp_path, text, "full.toml"))
    left_out = scenario.load(_write(tmp_path, bare, "bare.toml"))
    assert full.envelope == left_out.envelope
    assert full.raw["controller"] == left_out.raw["controller"]


def test_units_are_converted_once(tmp_path):
    s = scenario.load(_write(tmp_path, "[touchdown]\nmax_heading_deg = 5\nmax_speed_kt = 200\n[cones]\nheading_deg_per_ft = 0.1\n"))
    assert s.touchdown.psi_half_rad == pytest.approx(math.radians(5.0))
    assert s.touchdown.max_speed_fps == pytest.approx(200 * FPS_PER_KT)
    assert s.cones.heading_rad_per_ft == pytest.approx(math.radians(0.1))
    assert s.raw["touchdown"]["max_heading_deg"] == 5.0


@pytest.mark.parametrize("text, match", [
    ("[runway]\nlatitude_deg = 'north'\n", r"s\.toml: \[runway\] latitude_deg: expected a number, got str"),
    ("[runway]\nlatitude = 28.0\n", r"\[runway\] latitude: the key has no unit.*latitude_deg"),
    ("[runway]\nlattitude_deg = 28.0\n", r"\[runway\] lattitude_deg: unknown key \(expected one of"),
    ("[runways]\nlatitude_deg = 28.0\n", r"\[runways\]: unknown section"),
    ("[touchdown]\nmax_sink_fps = -1\n", r"\[touchdown\] max_sink_fps: expected a value in \[0, 100\], got -1"),
    ("[touchdown]\nmax_sink_fps = true\n", r"max_sink_fps: expected a number, got bool"),
    ("[touchdown]\nmax_sink_fps = nan\n", r"max_sink_fps: expected a finite number"),
    ("[flight_domain]\nmin_speed_kt = 250\nmax_speed_kt = 200\n", r"min_speed_kt = 250 must be below max_speed_kt = 200"),
    ("[touchdown]\nmax_speed_kt = 320\n", r"\[touchdown\] speeds 150\.\.320 kt must lie inside \[flight_domain\]"),
    ("[wind]\nprofile = 'nowhere.csv'\n", r"\[wind\] profile: wind file .*nowhere\.csv' not found"),
    ("[vehicle]\nfolder = 'no/such/folder'\n", r"\[vehicle\] folder: no rlv\.xml in 'no/such/folder'"),
    ("name = \n", r"s\.toml: not valid TOML"),
    ("speed = 3\n", r"s\.toml: speed: unknown key"),
    ("[envelope]\nslow_speed_axis = false\ngamma_state_below_ft = 160.0\n",
     r"\[envelope\] gamma_state_below_ft = 160: .*slow_speed_axis = true"),
    ("[envelope]\nformulation = 'paper'\ngamma_state_below_ft = 160.0\n",
     r"\[envelope\] gamma_state_below_ft = 160: .*slow_speed_axis = true"),
    ("[envelope]\ngamma_state_min_deg = -12.0\n",
     r"\[envelope\] gamma_state_min_deg = -12: expected a whole number of 1\.5 deg steps below -1 deg .*"
     r"e\.g\. -13 or -11\.5"),
    ("[envelope]\ngamma_state_min_deg = -5.5\n",
     r"\[envelope\] gamma_state_min_deg: expected a value in \[-60, -10\], got -5\.5"),
    ("[envelope]\nformulation = 'paper'\nslow_speed_axis = true\n",
     r"\[envelope\] slow_speed_axis = true: .*expected false with formulation 'paper'"),
    ("[envelope]\nformulation = 'paper'\nlong_margin_ft = 25.0\n",
     r"\[envelope\] long_margin_ft = 25: .*expected 0 with formulation 'paper'"),
    ("[envelope]\nformulation = 'paper'\nheading_margin_deg = 2.5\n",
     r"\[envelope\] heading_margin_deg = 2.5: .*expected 0 with formulation 'paper'"),
    ("[envelope]\nheading_margin_deg = 10.0\n",
     r"\[envelope\] heading_margin_deg = 10: expected less than \[touchdown\] max_heading_deg = 10"),
    ("[controller]\nenabled = false\ncompare_without = true\n",
     r"s\.toml: \[controller\] compare_without = true: .*expected enabled = true"),
    ("[controller]\ncompare_without = 1\n", r"\[controller\] compare_without: expected true or false"),
    ("[envelope]\nlong_margin_ft = 200.0\n",
     r"\[envelope\] long_margin_ft = 200: expected less than the touchdown box's length, 2 x \[touchdown\] "
     r"half_length_ft = 200 ft"),
])
def test_bad_scenarios_are_refused_with_the_file_key_and_expectation(tmp_path, text, match):
    with pytest.raises(InputError, match=match):
        scenario.load(_write(tmp_path, text))


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match=r"nope\.toml: scenario file not found"):
        scenario.load(tmp_path / "nope.toml")


def test_wind_csv_is_relative_to_the_scenario(tmp_path):
    (tmp_path / "w.csv").write_text("altitude_ft,mean_wx_fps,mean_wy_fps,sigma_wx_fps,sigma_wy_fps\n0,1,2,3,4\n1000,1,2,3,4\n")
    s = scenario.load(_write(tmp_path, "[wind]\nprofile = 'w.csv'\n"))
    assert s.wind_profile == str((tmp_path / "w.csv").resolve())


def test_a_scenario_sent_to_a_worker_needs_neither_its_file_nor_its_wind_csv(tmp_path):
    """A Dask worker on another host gets the pickled Scenario: the run's problem (its
    winds) and the log's metadata (the file's SHA-256) must come from it, not from files
    at the client's paths."""
    import hashlib
    import pickle
    from types import SimpleNamespace

    from testbed import envelope, flyrun

    (tmp_path / "w.csv").write_text("altitude_ft,mean_wx_fps,mean_wy_fps,sigma_wx_fps,sigma_wy_fps\n0,1,2,3,4\n1000,5,6,7,8\n")
    path = _write(tmp_path, "name = 'sent'\n[wind]\nprofile = 'w.csv'\n")
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    sent = pickle.dumps(scenario.load(path))
    path.unlink()
    (tmp_path / "w.csv").unlink()
    s = pickle.loads(sent)
    problem = envelope.Problem.from_scenario(s)
    assert problem.wind.mean_wx_fps.tolist() == [1.0, 5.0] and problem.wind.sigma_wy_fps.tolist() == [4.0, 8.0]
    setup = flyrun.setup(s, SimpleNamespace(meta={}, sixd=None))  # the fields of an Envelope setup reads
    assert setup.metadata["scenario_sha256"] == sha == s.sha256


@pytest.mark.parametrize("text,match", [
    ("[flight_domain]\nmax_altitude_ft = 2000.0\n",
     r"\[initial\] max_altitude_ft = 3000: expected at or below \[flight_domain\] max_altitude_ft = 2000"),
    ("[initial]\nmin_speed_kt = 140.0\n",
     r"\[initial\] min_speed_kt = 140: expected at or above \[flight_domain\] min_speed_kt = 150"),
    ("[flight_domain]\nmin_x_ft = -8000.0\n",
     r"\[initial\] min_x_ft = -9000: expected at or above \[flight_domain\] min_x_ft = -8000"),
    ("[initial]\nmax_y_ft = 12000.0\n",
     r"\[initial\] max_y_ft = 12000: expected at or below \[flight_domain\] max_abs_y_ft = 10000"),
    ("[initial]\nmin_y_ft = -12000.0\n",
     r"\[initial\] min_y_ft = -12000: expected at or above minus \[flight_domain\] max_abs_y_ft = 10000"),
    ("[flight_domain]\nmin_gamma_deg = -15.0\n",
     r"\[initial\] min_gamma_deg = -20: expected at or above \[flight_domain\] min_gamma_deg = -15"),
])
def test_an_initial_box_outside_the_flight_domain_is_refused_before_flying(tmp_path, text, match):
    """Where runs are flown (campaign, fly: testbed.flyrun.setup) every start must lie in
    the flight domain, else it fails at its first check; a scenario that only computes an
    envelope loads (its box is never drawn from)."""
    s = scenario.load(_write(tmp_path, text))
    with pytest.raises(InputError, match=match):
        scenario.check_initial_box(s)
    scenario.check_initial_box(scenario.load(_write(tmp_path, "", "fine.toml")))
