"""The check the project exists for, on the shipped main scenario (scenarios/quickstart.toml:
its energy-aware envelope, its seed and its 24 careless-pilot runs, flown without logs): every run
started inside the envelope with the margin lands within every constraint in sampled winds
inside the bound. Its companions on the same envelope: the same starts with the
controller off land less often, and starts outside the envelope under the worst-case wind
mostly fail. The envelope is computed here, in a fresh cache (about 2.5 min on two cores).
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
    the controller off, and of outside starts under the worst-case wind, keyed "on",
    "off", "outside"."""
    root = tmp_path_factory.mktemp("quickstart")
    text = QUICKSTART.read_text()
    # the variants below rely on these
    assert "\n[wind_sampling]" not in text and "enabled = true" in text and 'distribution = "inside"' in text
    variants = {
        "on": _variant(root, "on", text),
        "off": _variant(root, "off", text.replace("enabled = true", "enabled = false")),
        "outside": _variant(root, "outside", text.replace('distribution = "inside"', 'distribution = "outside"')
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


def test_the_same_starts_without_the_controller_land_less_often(quickstart_rows):
    on, off = quickstart_rows["on"], quickstart_rows["off"]
    assert [r["h0_ft"] for r in off] == [r["h0_ft"] for r in on]  # the same starts
    landed = {name: sum(r["outcome"] == "landed" for r in rows) for name, rows in quickstart_rows.items()}
    assert landed["off"] < landed["on"] / 2, landed


def test_outside_starts_under_the_worst_case_wind_mostly_fail(quickstart_rows):
    rows = quickstart_rows["outside"]
    assert all(r["grp"] == "outside" and r["margin0"] <= -0.05 for r in rows)
    landed = sum(r["outcome"] == "landed" for r in rows)
    assert landed < len(rows) / 2, [(r["outcome"], r["reason"]) for r in rows]
