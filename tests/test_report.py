"""The campaign report: Wilson intervals, the split by start group, per-constraint
violation rates, summary.json/summary.md and the plots, rebuilt from a store. Rows are
synthetic (this tests the report, not flights); the trajectory comes from a real MCAP log."""

import json
import math

import pytest

from testbed import report
from testbed.cli import main
from testbed.mcaplog import write_mcap
from testbed.record import FlightRecord
from testbed.store import COLUMNS, Store

SCENARIO = """name = "synthetic"
[initial]
distribution = "box"
[campaign]
runs = 8
seed = 3
"""


def _row(k, grp, margin0, outcome, sink=None, speed_fps=300.0, x=0.0, ok=None, interventions=0):
    r = {c: None for c in COLUMNS}
    r.update(run_index=k, seed=3, grp=grp, margin0=margin0, h0_ft=2000.0, outcome=outcome, traceback="",
             reason="" if outcome == "landed" else {"failure": "left the domain", "error": "RuntimeError",
                                                    "touchdown_violation": "sink"}[outcome],
             interventions=interventions, intervention_s=2.0 * interventions, min_margin=None if margin0 is None else margin0 - 0.01,
             wall_s=1.0, jsbsim_s=0.75, landed=int(outcome == "landed"))
    if sink is not None:
        oks = dict(ok_sink=1, ok_speed=1, ok_x=1, ok_y=1, ok_heading=1, ok_contact=1)
        oks.update(ok or {})
        r.update(td_t_s=40.0, td_x_ft=x, td_y_ft=-x / 2, td_sink_fps=sink, td_speed_fps=speed_fps, td_psi_rad=0.01, **oks)
    return r


ROWS = [
    _row(0, "inside", 0.20, "landed", sink=8.0, x=20.0, interventions=1),
    _row(1, "inside", 0.06, "landed", sink=12.0, x=-50.0),
    _row(2, "inside", 0.10, "touchdown_violation", sink=25.0, x=10.0, ok={"ok_sink": 0}, interventions=2),
    _row(3, "boundary", 0.01, "landed", sink=15.0, x=90.0),
    _row(4, "boundary", -0.015, "touchdown_violation", sink=30.0, x=150.0, ok={"ok_sink": 0, "ok_x": 0}),
    _row(5, "outside", -0.30, "failure"),
    _row(6, "outside", None, "error"),
    _row(7, "outside", -0.03, "failure"),
]


def test_wilson_interval_matches_the_textbook_values():
    assert report.wilson_interval(5, 10) == pytest.approx([0.2366, 0.7634], abs=1e-4)
    assert report.wilson_interval(0, 10) == pytest.approx([0.0, 0.2775], abs=1e-4)
    assert report.wilson_interval(10, 10) == pytest.approx([0.7225, 1.0], abs=1e-4)
    assert report.wilson_interval(0, 0) == [0.0, 1.0]
    assert all(report.wilson_interval(0, n)[0] == 0.0 and report.wilson_interval(n, n)[1] == 1.0 for n in range(1, 500))
    for k, n in [(1, 3), (17, 40), (399, 400)]:
        lo, hi = report.wilson_interval(k, n)
        assert lo < k / n < hi


@pytest.fixture
def campaign_dir(tmp_path):
    campaign = dict(name="synthetic", scenario_path=str(tmp_path / "s.toml"), scenario_text=SCENARIO,
                    scenario_sha256="0" * 64, seed=3, runs=8, code_version="test", envelope_key="",
                    started_utc="2025-01-01T00:00:00+00:00")
    with Store.create(tmp_path / "results.sqlite", campaign) as store:
        for r in ROWS:
            store.add(r)
    # A real MCAP log for run 0: a straight descent to the threshold.
    rec = FlightRecord({"run_index": 0})
    for i in range(50):
        t = 0.5 * i
        rec.append(t, [2000.0 - 40.0 * i, -8000.0 + 160.0 * i, 5.0 * i, 320.0, -0.2, 0.0], 0.1, 0.0, 0.1, 0.0, (0.0, 0.0),
                   margin=0.2, inside=True, intervening=False)
    (tmp_path / "runs").mkdir()
    write_mcap(tmp_path / "runs" / "run-0.mcap", rec.finish())
    return tmp_path


def test_summary_splits_by_start_group(campaign_dir):
    s = report.write_report(campaign_dir, csv=True, progress=lambda _line: None)
    on_disk = json.loads((campaign_dir / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(s))
    assert s["runs"] == 8 and s["complete"] and s["landed"] == 3
    g = s["groups"]
    assert set(g) == {"inside", "boundary", "outside"}
    assert (g["inside"]["runs"], g["inside"]["landed"]) == (3, 2)
    assert (g["boundary"]["runs"], g["boundary"]["landed"]) == (2, 1)
    assert (g["outside"]["runs"], g["outside"]["landed"]) == (3, 0)
    assert g["inside"]["success_rate"] == pytest.approx(2 / 3)
    assert g["inside"]["ci95"] == pytest.approx(report.wilson_interval(2, 3))
    assert g["outside"]["success_rate"] == 0.0 and g["outside"]["ci95"][0] == 0.0
    # Violation rates among the runs that touched down.
    assert g["boundary"]["touchdowns"] == 2
    assert g["boundary"]["violation_rates"]["sink"] == 0.5 and g["boundary"]["violation_rates"]["x"] == 0.5
    assert g["inside"]["violation_rates"]["sink"] == pytest.approx(1 / 3)
    assert g["outside"]["touchdowns"] == 0 and g["outside"]["violation_rates"]["sink"] is None
    assert g["outside"]["outcomes"] == {"landed": 0, "touchdown_violation": 0, "failure": 2, "error": 1}
    assert s["all"]["reasons"] == {"left the domain": 2, "sink": 2, "RuntimeError": 1}
    assert g["inside"]["interventions"] == {"runs_with_intervention": 2, "mean_count": 1.0, "mean_time_s": 2.0}
    assert s["wall_s"] == 8.0 and s["jsbsim_s"] == 6.0
    md = (campaign_dir / "summary.md").read_text()
    assert "| inside | 3 | 2 | 66.7 % |" in md and "| all | 8 | 3 | 37.5 % |" in md
    assert (campaign_dir / "results.csv").read_text().count("\n") == 9
    assert s["envelope_warnings"] is None and "No envelope.npz in this folder" in md  # no envelope: not checked


def test_an_unconverged_envelope_is_said_first_in_the_report(campaign_dir, coarse):
    """The campaign's envelope.npz with a value that did not converge (envelope.unconverged):
    summary.json lists the warning and summary.md says it before the tables; with the
    converged envelope, no warning."""
    import reach
    from testbed import envelope

    env = coarse[3]
    for converged in (True, False):
        fast = reach.ValueFunction(env.fast.grid, env.fast.values, dict(env.fast.metadata, converged=converged))
        envelope.Envelope(fast, env.slow, env.sixd, env.meta, terminal=env.terminal).save(campaign_dir / "envelope.npz")
        s = report.write_report(campaign_dir, progress=lambda _line: None)
        md = (campaign_dir / "summary.md").read_text()
        assert json.loads((campaign_dir / "summary.json").read_text())["envelope_warnings"] == s["envelope_warnings"]
        if converged:
            assert s["envelope_warnings"] == [] and "not converged" not in md and "No envelope.npz" not in md
        else:
            assert len(s["envelope_warnings"]) == 1 and "fast value did not converge" in s["envelope_warnings"][0]
            assert md.index("**The envelope is not converged**: the fast value") < md.index("| start |")
    (campaign_dir / "envelope.npz").write_bytes(b"not an envelope")  # unreadable: the tables all the same
    s = report.write_report(campaign_dir, progress=lambda _line: None)
    assert s["runs"] == 8 and len(s["envelope_warnings"]) == 1, s["envelope_warnings"]
    assert "envelope.npz" in s["envelope_warnings"][0] and "not checked" in s["envelope_warnings"][0]
    assert "not checked, and no envelope slice is drawn" in (campaign_dir / "summary.md").read_text()


def test_plots_are_pngs_and_the_track_is_read_from_mcap(campaign_dir):
    t, h, x, y = report.read_track(campaign_dir / "runs" / "run-0.mcap")
    assert len(t) == 50 and h[0] == 2000.0 and x[-1] == pytest.approx(-8000.0 + 160.0 * 49) and y[10] == 50.0
    report.write_report(campaign_dir, progress=lambda _line: None)
    for name in report.PLOTS:
        png = (campaign_dir / "plots" / f"{name}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_report_command_rebuilds_from_the_store(campaign_dir, capsys):
    assert main(["report", str(campaign_dir), "--csv"]) == 0
    assert "| outside | 3 | 0 | 0.0 % |" in capsys.readouterr().out
    assert (campaign_dir / "results.csv").is_file() and (campaign_dir / "plots" / "dispersion.png").is_file()
    assert main(["report", str(campaign_dir / "nothing")]) == 2
    assert "no results store" in capsys.readouterr().err


def test_summary_of_an_unfinished_campaign(campaign_dir):
    s = report.summarize([r for r in ROWS if r["run_index"] < 2], {
        "name": "x", "seed": 3, "code_version": "t", "runs": 8, "scenario_text": SCENARIO, "scenario_path": "s.toml"})
    assert s["runs"] == 2 and not s["complete"] and s["groups"]["boundary"]["success_rate"] is None
    assert math.isclose(s["success_rate"], 1.0)
    with pytest.raises(ValueError, match="group 'box'"):
        report.summarize([{**ROWS[0], "grp": "box"}], {
            "name": "x", "seed": 3, "code_version": "t", "runs": 8, "scenario_text": SCENARIO, "scenario_path": "s.toml"})


def test_mcnemar_exact_p_values():
    """Two-sided exact McNemar: 10 discordant pairs all one way, p = 2 / 2^10; the test is
    symmetric; no discordant pair, p = 1; 5 against 5, p = 1."""
    from testbed.report import mcnemar_p
    assert mcnemar_p(10, 0) == pytest.approx(2.0 / 1024.0, rel=1e-12)
    assert mcnemar_p(0, 10) == mcnemar_p(10, 0)
    assert mcnemar_p(0, 0) == 1.0 and mcnemar_p(5, 5) == pytest.approx(1.0)
    # 7 against 2: 2 * P(X <= 2), X ~ B(9, 1/2) = 2 * (1 + 9 + 36) / 512
    assert mcnemar_p(7, 2) == pytest.approx(2.0 * 46.0 / 512.0, rel=1e-12)


def test_the_paired_comparison_is_counted_per_run_and_drawn(tmp_path):
    """summarize with the rows flown without the controller: their own figures, and each
    run against its twin (by run index), per group and over all; the plot is drawn where
    an arm lands 0 of n and the other n of n (Wilson's bounds are then 0 and 1 exactly: the
    formula's round-off, 1.4e-17 at 0 of 24, made a negative error bar)."""
    campaign = dict(name="synthetic", seed=3, runs=24, code_version="x", scenario_path="s.toml",
                    scenario_text=SCENARIO.replace("runs = 8", "runs = 24")
                    + "[controller]\nenabled = true\ncompare_without = true\n")
    on = [_row(k, "inside", 0.1, "landed" if k != 5 else "failure") for k in range(24)]
    off = [_row(k, "inside", 0.1, "landed" if k in (5, 7) else "failure") for k in range(24)]
    summary = report.summarize(on, campaign, off)
    paired = summary["paired"]["all"]
    assert summary["without_controller"]["landed"] == 2 and summary["landed"] == 23
    assert (paired["pairs"], paired["both_landed"], paired["landed_only_with_controller"],
            paired["landed_only_without_controller"], paired["neither_landed"]) == (24, 1, 22, 1, 0)
    assert paired["mcnemar_exact_p"] == pytest.approx(report.mcnemar_p(22, 1))
    assert summary["paired"]["groups"]["inside"] == paired and summary["paired"]["groups"]["outside"]["pairs"] == 0
    assert "| all | 24 | 23 of 24 |" in report.markdown(summary)
    every = report.summarize([_row(k, "inside", 0.1, "landed") for k in range(24)], campaign,
                             [_row(k, "inside", 0.1, "failure") for k in range(24)])
    assert every["without_controller"]["ci95"][0] == 0.0 and every["ci95"][1] == 1.0
    report.plot_with_and_without(tmp_path / "both.png", every)
    assert (tmp_path / "both.png").stat().st_size > 0


def test_reasons_are_counted_by_kind_without_their_figures():
    reasons = {"stall: V = 149.9 kt below 150 kt": 3, "sink rate, x": 2, "stall: V = 148.0 kt below 150 kt": 2,
               "left the flight domain: |y| = 6002 ft above 6000 ft": 1, "structural contact: nose tip": 1}
    assert report.reason_kinds(reasons) == {"stall: V": 5, "sink rate, x": 2, "left the flight domain: |y|": 1,
                                            "structural contact: nose tip": 1}
    assert next(iter(report.reason_kinds(reasons))) == "stall: V"  # most first


def test_a_pair_with_an_error_row_is_left_out_of_the_paired_counts():
    """A flight that errs (the simulation or its worker failed) gives no verdict: its pair
    is counted apart, not as a landing only with (or only without) the controller."""
    campaign = dict(name="synthetic", seed=3, runs=4, code_version="x", scenario_path="s.toml",
                    scenario_text=SCENARIO.replace("runs = 8", "runs = 4")
                    + "[controller]\nenabled = true\ncompare_without = true\n")
    on = [_row(k, "inside", 0.1, "landed") for k in range(4)]
    off = [_row(0, "inside", 0.1, "error"), _row(1, "inside", 0.1, "failure"), _row(2, "inside", 0.1, "failure"),
           _row(3, "inside", 0.1, "landed")]
    summary = report.summarize(on, campaign, off)
    paired = summary["paired"]["all"]
    assert (paired["pairs"], paired["error_pairs_left_out"], paired["landed_only_with_controller"],
            paired["both_landed"]) == (3, 1, 2, 1)
    assert summary["without_controller"]["all"]["outcomes"]["error"] == 1  # still counted in its own side's figures
    assert "- 1 pairs with an error row (either flight) are left out of the paired counts" in report.markdown(summary)
