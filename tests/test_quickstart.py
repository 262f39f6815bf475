"""The check the project exists for, on the shipped main scenario (scenarios/quickstart.toml:
its energy-aware envelope, its seed and its 24 careless-pilot runs, flown without logs): every run
started inside the envelope with the margin lands within every constraint in sampled winds
inside the bound, and under the envelope's worst-case wind. Its companions on the same
envelope: the same starts with the controller off land less often (under either wind),
and starts outside the envelope under the worst-case wind mostly fail. The envelope is computed here, in a fresh cache (about 2.5 min on two cores).
"""

from pathlib import Path

import pytest

from conftest import assert_every_inside_run_landed
from testbed import envelope, scenario
from testbed.flyrun import fly_run

QUICKSTART = Path(__file__).resolve().parents[1] / "scenarios" / "quickstart.toml"


def _variant(root, name, text):
    """A variant of quickstart.toml, written to root and loaded."""
    path = root / f"{name}.toml"
    path.write_text(text)
    return scenario.load(path)


@pytest.fixture(scope="module")
def quickstart_rows(tmp_path_factory):
    """Rows of quickstart.toml's runs as shipped (controller on), of the same starts with
    the controller off, of outside starts under the worst-case wind, and of the inside
    starts under the worst-case wind with the controller on and off, keyed "on", "off",
    "outside", "worst-on", "worst-off"."""
    root = tmp_path_factory.mktemp("quickstart")
    text = QUICKSTART.read_text()
    # the variants below rely on these
    assert "\n[wind_sampling]" not in text and "enabled = true" in text and 'distribution = "inside"' in text
    variants = {
        "on": _variant(root, "on", text),
        "off": _variant(root, "off", text.replace("enabled = true", "enabled = false")),
        "outside": _variant(root, "outside", text.replace('distribution = "inside"', 'distribution = "outside"')
                            + '\n[wind_sampling]\nmode = "worst-case"\n'),
        # the same inside starts under the envelope's own worst-case wind (stop 33: 24 and 0 land)
        "worst-on": _variant(root, "worst-on", text + '\n[wind_sampling]\nmode = "worst-case"\n'),
        "worst-off": _variant(root, "worst-off", text.replace("enabled = true", "enabled = false")
                              + '\n[wind_sampling]\nmode = "worst-case"\n'),
    }
    env, env_file, loaded = envelope.compute_or_load(envelope.Problem.from_scenario(variants["on"]), root / "cache",
                                                     progress=lambda _m: None)
    assert not loaded
    return {name: [fly_run(scn, k, None, env, env_file, log_mcap=False) for k in range(scn.raw["campaign"]["runs"])]
            for name, scn in variants.items()}


def test_every_quickstart_run_from_inside_lands(quickstart_rows):
    assert len(quickstart_rows["on"]) == 24
    assert_every_inside_run_landed(quickstart_rows["on"], 0.05)


def test_every_quickstart_run_from_inside_lands_under_the_worst_case_wind(quickstart_rows):
    """The envelope's claim against the wind it was computed for: at every guidance step
    the wind of the bound that most reduces the margin."""
    rows = quickstart_rows["worst-on"]
    assert [r["h0_ft"] for r in rows] == [r["h0_ft"] for r in quickstart_rows["on"]]  # the same starts
    assert all(r["wind_mode"] == "worst-case" for r in rows)
    assert_every_inside_run_landed(rows, 0.05)


@pytest.mark.parametrize("wind", ["sampled", "worst-case"])
def test_the_same_starts_without_the_controller_land_less_often(quickstart_rows, wind):
    on, off = (quickstart_rows["on"], quickstart_rows["off"]) if wind == "sampled" else (
        quickstart_rows["worst-on"], quickstart_rows["worst-off"])
    assert [r["h0_ft"] for r in off] == [r["h0_ft"] for r in on]  # the same starts
    landed = {name: sum(r["outcome"] == "landed" for r in rows) for name, rows in (("on", on), ("off", off))}
    assert landed["off"] < landed["on"] / 2, landed


def test_outside_starts_under_the_worst_case_wind_mostly_fail(quickstart_rows):
    rows = quickstart_rows["outside"]
    assert all(r["grp"] == "outside" and r["margin0"] <= -0.05 for r in rows)
    landed = sum(r["outcome"] == "landed" for r in rows)
    assert landed < len(rows) / 2, [(r["outcome"], r["reason"]) for r in rows]
