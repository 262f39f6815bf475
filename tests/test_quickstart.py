"""The check the project exists for, on the shipped main scenario (scenarios/quickstart.toml:
its energy-aware envelope, its seed and its 24 careless-pilot runs, flown as the main job
flies them, by run_campaign, its store and summary.json read back; the variants flown
without logs): every run
started inside the envelope with the margin lands within every constraint in sampled winds
inside the bound, and under the envelope's worst-case wind. Its companions on the same
envelope: the same starts with the controller off (the campaign's own paired flights,
[controller] compare_without, and under the worst-case wind) land less often,
and starts outside the envelope under the worst-case wind mostly fail. The envelope is computed here, in a fresh cache (about 2.5 min on two cores).
"""

import json
from pathlib import Path

import pytest

from conftest import assert_every_inside_run_landed
from testbed import envelope, scenario
from testbed.campaign import run_campaign
from testbed.flyrun import fly_run
from testbed.store import FILENAME, RUNS, WITHOUT_CONTROLLER, Store

QUICKSTART = Path(__file__).resolve().parents[1] / "scenarios" / "quickstart.toml"


def _variant(root, name, text):
    """A variant of quickstart.toml, written to root and loaded."""
    path = root / f"{name}.toml"
    path.write_text(text)
    return scenario.load(path)


@pytest.fixture(scope="module")
def quickstart_rows(tmp_path_factory):
    """Rows of quickstart.toml's runs as shipped (controller on) and of their paired
    flights with the controller off (the campaign's two tables), of outside starts under
    the worst-case wind, and of the inside starts under the worst-case wind with the
    controller on and off, keyed "on", "off", "outside", "worst-on", "worst-off"; and the
    campaign's summary.json, "summary"."""
    root = tmp_path_factory.mktemp("quickstart")
    text = QUICKSTART.read_text()
    # the variants below rely on these
    assert "\n[wind_sampling]" not in text and "compare_without = true" in text and 'distribution = "inside"' in text
    variants = {
        "on": _variant(root, "on", text),
        "outside": _variant(root, "outside", text.replace('distribution = "inside"', 'distribution = "outside"')
                            + '\n[wind_sampling]\nmode = "worst-case"\n'),
        # the same inside starts under the envelope's own worst-case wind (stop 33: 24 and 0 land)
        "worst": _variant(root, "worst", text + '\n[wind_sampling]\nmode = "worst-case"\n'),
    }
    env, env_file, loaded = envelope.compute_or_load(envelope.Problem.from_scenario(variants["on"]), root / "cache",
                                                     progress=lambda _m: None)
    assert not loaded
    rows = {name: [fly_run(variants[variant], k, None, env, env_file, log_mcap=False, table=table)
                   for k in range(variants[variant].raw["campaign"]["runs"])]
            for name, variant, table in (("outside", "outside", RUNS), ("worst-on", "worst", RUNS),
                                         ("worst-off", "worst", WITHOUT_CONTROLLER))}
    # the shipped scenario as the main job flies it: `glideback campaign` (in this process,
    # logs and report on), its rows read back from the store, its summary kept
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GLIDEBACK_CACHE", str(root / "cache"))
        run_campaign(variants["on"].source, root / "campaign", workers=1, progress=lambda _m: None)
    with Store.open(root / "campaign" / FILENAME) as store:
        rows["on"], rows["off"] = store.rows(), store.rows(WITHOUT_CONTROLLER)
    rows["summary"] = json.loads((root / "campaign" / "summary.json").read_text())
    rows["approach"] = _approach_flights(variants["on"], env)
    return rows


def _approach_flights(scn, env, n=40):
    """(landed within every limit, margin at the start) of the approach guidance alone,
    in calm air, from n seeded starts near its glide slope inside the scenario's domain."""
    import math

    import numpy as np

    from testbed.closedloop import fly
    from testbed.guidance import Approach
    from testbed.sim import RLVSim
    from testbed.units import FPS_PER_KT

    vehicle, rng, out = envelope.Problem.from_scenario(scn).vehicle, np.random.default_rng(7), []
    for _ in range(n):
        x = rng.uniform(-14000.0, -6000.0)
        state = np.array([-x * math.tan(math.radians(9.0)) + rng.uniform(-300.0, 300.0), x, rng.uniform(-500.0, 500.0),
                          rng.uniform(220.0, 250.0) * FPS_PER_KT, math.radians(rng.uniform(-10.0, -8.5)),
                          math.radians(rng.uniform(-5.0, 5.0))])
        flight = fly(RLVSim(list(state), alpha0=math.radians(6.0), runway=scn.runway),
                     Approach.for_vehicle(vehicle, scn.runway.elevation_ft))
        landed = flight.touchdown is not None and all(ok for _v, _l, ok in scn.touchdown.check(flight.touchdown).values())
        out.append((landed, float(env.margin(state))))
    return out


def test_every_quickstart_run_from_inside_lands(quickstart_rows):
    """Through the main job itself: the campaign's store and its summary.json."""
    assert len(quickstart_rows["on"]) == 24
    assert_every_inside_run_landed(quickstart_rows["on"], 0.05)
    summary = quickstart_rows["summary"]
    inside = summary["groups"]["inside"]
    assert summary["runs"] == 24 and (inside["runs"], inside["landed"], inside["success_rate"]) == (24, 24, 1.0)
    assert 0.85 < inside["ci95"][0] < 0.87 and inside["ci95"][1] == 1.0  # Wilson's for 24 of 24: 0.862 to 1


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
    if wind == "sampled":  # the main job's own report of it: the paired counts and McNemar's test
        paired = quickstart_rows["summary"]["paired"]["all"]
        assert quickstart_rows["summary"]["without_controller"]["landed"] == landed["off"]
        both = list(zip(on, off))
        assert (paired["pairs"], paired["landed_only_with_controller"], paired["landed_only_without_controller"]) == (
            24, sum(a["landed"] and not b["landed"] for a, b in both), sum(b["landed"] and not a["landed"] for a, b in both))
        assert paired["mcnemar_exact_p"] < 0.01, paired


def test_outside_starts_under_the_worst_case_wind_mostly_fail(quickstart_rows):
    rows = quickstart_rows["outside"]
    assert all(r["grp"] == "outside" and r["margin0"] <= -0.05 for r in rows)
    landed = sum(r["outcome"] == "landed" for r in rows)
    assert landed < len(rows) / 2, [(r["outcome"], r["reason"]) for r in rows]


def test_the_envelope_is_not_trivially_conservative(quickstart_rows):
    """Most states from which the approach guidance alone lands in calm air are inside the
    envelope, though it is computed against every wind of the bound (stop 33: 22 of the 25
    of 40 that landed; the 15 the approach does not land are all inside too: there the
    envelope's own command is needed)."""
    flights = quickstart_rows["approach"]
    margins = [m for landed, m in flights if landed]
    assert len(margins) >= 10, flights
    assert sum(m > 0.0 for m in margins) > len(margins) / 2, margins
