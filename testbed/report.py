"""The report of a campaign, rebuilt from its results store: `summary.json`, `summary.md`
and PNG plots in `plots/`, in the campaign's output folder (`glideback report DIR`).

Runs are split by where they started: `inside` the envelope, near its `boundary`, or
`outside` (the row's group, testbed.initial: a start drawn from the plain box is placed
by its initial margin there). For each group: runs,
landed (touchdown within every constraint), the success rate with its 95 % Wilson score
interval, the outcome counts, the violation rate of each touchdown constraint among the
runs that touched down, failure reasons, and the safety controller's interventions.

With [controller] compare_without the runs flown again without the controller (the
store's table runs_without_controller) are summed up the same way under
`without_controller`, and `paired` compares each run K with its twin: landed with the
controller and not without it, the reverse, both, neither, and McNemar's exact test of
the discordant pairs (two-sided), per group and over all; `results-without-controller.csv`
and the plot `with_and_without_controller.png` (success rates with their intervals, per
group) come with them.

Plots (matplotlib, Agg backend, no display needed): touchdown dispersion over the runway
box, sink-rate and touchdown-speed histograms with their limits, success against the
initial margin, and ground tracks and height profiles over envelope slices, read from the
runs' MCAP logs (`runs/run-K.mcap`, channel /state) when they were written.
"""

import json
import math
import sys
import tomllib
from collections import Counter
from pathlib import Path

import numpy as np

from testbed import scenario as scenario_mod
from testbed.envelope import load, unconverged
from testbed.errors import InputError
from testbed.slow_slices import slow_margins
from testbed.store import FILENAME, WITHOUT_CONTROLLER, Store, tables_of
from testbed.units import FPS_PER_KT

GROUPS = ("inside", "boundary", "outside")
CONSTRAINTS = ("sink", "speed", "x", "y", "heading", "contact")
OUTCOMES = ("landed", "touchdown_violation", "failure", "error")
Z95 = 1.959963984540054  # two-sided 95 % normal quantile
MAX_TRACKS = 200          # trajectories drawn at most (the first run indices)


def wilson_interval(successes, n, z=Z95):
    """The Wilson score interval [low, high] of a binomial proportion; [0, 1] for n = 0.
    At 0 of n the low end is 0 and at n of n the high end 1 exactly (the formula gives
    them but for round-off: 1.4e-17 at 0 of 24)."""
    if n == 0:
        return [0.0, 1.0]
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return [0.0 if successes == 0 else max(0.0, centre - half), 1.0 if successes == n else min(1.0, centre + half)]


def _stats(rows):
    n = len(rows)
    landed = sum(1 for r in rows if r["landed"])
    touched = [r for r in rows if r["ok_sink"] is not None]
    violations = {c: (sum(1 for r in touched if not r[f"ok_{c}"]) / len(touched) if touched else None)
                  for c in CONSTRAINTS}
    intervened = [r for r in rows if r["interventions"]]
    return {
        "runs": n, "landed": landed,
        "success_rate": landed / n if n else None, "ci95": wilson_interval(landed, n),
        "outcomes": {o: sum(1 for r in rows if r["outcome"] == o) for o in OUTCOMES},
        "touchdowns": len(touched),
        "violation_rates": violations,
        "reasons": dict(Counter(r["reason"] for r in rows if r["reason"]).most_common()),
        "interventions": {
            "runs_with_intervention": len(intervened),
            "mean_count": float(np.mean([r["interventions"] for r in rows])) if rows else None,
            "mean_time_s": float(np.mean([r["intervention_s"] for r in rows])) if rows else None,
        },
        "min_margin": _finite_min(r["min_margin"] for r in rows),
    }


def _finite_min(values):
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return min(finite) if finite else None


def _by_group(rows):
    by_group = {g: [] for g in GROUPS}
    for r in rows:
        if r["grp"] not in by_group:
            raise ValueError(f"run {r['run_index']}: group {r['grp']!r}, expected one of {', '.join(GROUPS)}")
        by_group[r["grp"]].append(r)
    return by_group


def mcnemar_p(only_with, only_without):
    """McNemar's exact two-sided p-value of a paired comparison: the discordant pairs are
    binomial(only_with + only_without, 1/2) when both arms land alike; 1 with none."""
    from scipy.stats import binomtest
    n = only_with + only_without
    return 1.0 if n == 0 else float(binomtest(only_with, n, 0.5).pvalue)


def _paired(rows, twins):
    """The paired counts of rows (with the controller) against their twins (dicts by run
    index), over the run indices both hold, leaving out the pairs where either flight is
    an "error" row (the simulation or its worker failed: no verdict on the flight), which
    are counted apart."""
    both = [(r, twins[r["run_index"]]) for r in rows if r["run_index"] in twins]
    pairs = [(bool(a["landed"]), bool(b["landed"])) for a, b in both if "error" not in (a["outcome"], b["outcome"])]
    only_with = sum(1 for a, b in pairs if a and not b)
    only_without = sum(1 for a, b in pairs if b and not a)
    return {"pairs": len(pairs), "error_pairs_left_out": len(both) - len(pairs),
            "both_landed": sum(1 for a, b in pairs if a and b),
            "landed_only_with_controller": only_with, "landed_only_without_controller": only_without,
            "neither_landed": sum(1 for a, b in pairs if not (a or b)),
            "mcnemar_exact_p": mcnemar_p(only_with, only_without)}


def compare_without_controller(rows, without):
    """The `without_controller` and `paired` parts of the summary: the runs flown again
    without the controller (their stats, per group and over all, as the runs'), and each
    run K against its twin."""
    twins = {r["run_index"]: r for r in without}
    by_group, overall = _by_group(without), _stats(without)
    mine = _by_group(rows)
    return ({"runs": len(without), "landed": overall["landed"], "success_rate": overall["success_rate"],
             "ci95": overall["ci95"], "groups": {g: _stats(rs) for g, rs in by_group.items()}, "all": overall},
            {"groups": {g: _paired(rs, twins) for g, rs in mine.items()}, "all": _paired(rows, twins)})


def summarize(rows, campaign, without=None):
    """The summary dict of the stored rows of a campaign (its campaign-table row); without:
    the rows flown again without the controller ([controller] compare_without), or None."""
    raw = _raw(campaign)
    initial = raw["initial"]
    by_group = _by_group(rows)
    overall = _stats(rows)
    compared = {}
    if without is not None:
        compared["without_controller"], compared["paired"] = compare_without_controller(rows, without)
    return {
        "scenario": campaign["name"], "seed": campaign["seed"], "code_version": campaign["code_version"],
        "planned_runs": campaign["runs"], "runs": len(rows),
        "complete": len(rows) == campaign["runs"] and (without is None or len(without) == campaign["runs"]),
        "landed": overall["landed"], "success_rate": overall["success_rate"], "ci95": overall["ci95"],
        "guidance": raw["guidance"]["nominal"], "controller": raw["controller"]["enabled"],
        "initial_distribution": initial["distribution"], "wind_mode": raw["wind_sampling"]["mode"],
        "limits": dict(raw["touchdown"]),
        "groups": {g: _stats(rs) for g, rs in by_group.items()},
        "all": overall,
        **compared,
        "wall_s": float(sum(r["wall_s"] or 0.0 for r in rows + (without or []))),
        "jsbsim_s": float(sum(r["jsbsim_s"] or 0.0 for r in rows + (without or []))),
    }


def _raw(campaign):
    """The scenario's validated values (file units) from the text kept in the store."""
    return scenario_mod.validate(tomllib.loads(campaign["scenario_text"]), campaign["scenario_path"])


def _pct(x):
    return "-" if x is None else f"{100 * x:.1f} %"


def markdown(summary):
    """summary.md: the human-readable tables."""
    s, lim = summary, summary["limits"]
    lines = [f"# Campaign `{s['scenario']}`", "",
             f"{s['runs']} of {s['planned_runs']} runs"
             + (f" (and {s['without_controller']['runs']} of {s['planned_runs']} without the controller)"
                if "without_controller" in s else "")
             + f"{'' if s['complete'] else ' (incomplete: resume to fly the rest)'}, "
             f"seed {s['seed']}, guidance `{s['guidance']}`, safety controller {'on' if s['controller'] else 'off'}, "
             f"initial states `{s['initial_distribution']}`, winds `{s['wind_mode']}`, code {s['code_version']}.", ""]
    warnings = s.get("envelope_warnings")
    if warnings is None:
        lines += ["No envelope.npz in this folder: whether the envelope's values converged is not checked.", ""]
    lines += [f"**The envelope is not converged**: {w.removeprefix('warning: ')}." if "did not converge" in w
              else f"**{w.removeprefix('warning: ')}**." for w in warnings or ()]
    lines += [""] if warnings else []
    lines += [
             f"Landed = touchdown with sink <= {lim['max_sink_fps']:g} ft/s, speed {lim['min_speed_kt']:g} to "
             f"{lim['max_speed_kt']:g} kt, |x| <= {lim['half_length_ft']:g} ft, |y| <= {lim['half_width_ft']:g} ft, "
             f"|heading| <= {lim['max_heading_deg']:g} deg, on the main gear only.", "",
             "| start | runs | landed | success rate | 95 % CI (Wilson) | touchdown violation | failure | error |",
             "|---|---:|---:|---:|---|---:|---:|---:|"]
    for name, g in list(s["groups"].items()) + [("all", s["all"])]:
        lo, hi = g["ci95"]
        lines.append(f"| {name} | {g['runs']} | {g['landed']} | {_pct(g['success_rate'])} | "
                     f"[{100 * lo:.1f}, {100 * hi:.1f}] % | {g['outcomes']['touchdown_violation']} | "
                     f"{g['outcomes']['failure']} | {g['outcomes']['error']} |")
    lines += ["", "Violation rate of each touchdown constraint, among the runs that touched down:", "",
              "| start | touchdowns | " + " | ".join(CONSTRAINTS) + " |", "|---|---:|" + "---:|" * len(CONSTRAINTS)]
    for name, g in list(s["groups"].items()) + [("all", s["all"])]:
        lines.append(f"| {name} | {g['touchdowns']} | " + " | ".join(_pct(g["violation_rates"][c]) for c in CONSTRAINTS) + " |")
    lines += ["", "| start | runs with an intervention | mean interventions | mean time under the controller | lowest margin |",
              "|---|---:|---:|---:|---:|"]
    for name, g in list(s["groups"].items()) + [("all", s["all"])]:
        iv = g["interventions"]
        mean_n = "-" if iv["mean_count"] is None else f"{iv['mean_count']:.2f}"
        mean_t = "-" if iv["mean_time_s"] is None else f"{iv['mean_time_s']:.1f} s"
        low = "-" if g["min_margin"] is None else f"{g['min_margin']:.3f}"
        lines.append(f"| {name} | {iv['runs_with_intervention']} | {mean_n} | {mean_t} | {low} |")
    lines += ["", "Failure, violation and error reasons (all runs; each with its figures in summary.json):", ""]
    lines += [f"- {reason}: {n}" for reason, n in reason_kinds(s["all"]["reasons"]).items()] or ["- none"]
    if "paired" in s:
        lines += _markdown_compared(s)
    plots = list(PLOTS) + (["with_and_without_controller"] if "paired" in s else [])
    flights = "all flights, with the controller and without it" if "paired" in s else "all runs"
    lines += ["", f"Wall time {s['wall_s']:.1f} s over {flights}, of which {s['jsbsim_s']:.1f} s inside JSBSim's stepping.",
              "", "Plots: " + ", ".join(f"[{p}](plots/{p}.png)" for p in plots), ""]
    return "\n".join(lines)


def _markdown_compared(s):
    """summary.md's section on the runs flown again without the controller."""
    w, paired = s["without_controller"], s["paired"]
    lines = ["", "## With and without the safety controller", "",
             f"Every run flown again with the controller off ([controller] compare_without): the same start, wind "
             f"and nominal commands. {w['runs']} runs flown so.", "",
             "| start | pairs | landed with | 95 % CI | landed without | 95 % CI | only with | only without | "
             "McNemar exact p |", "|---|---:|---:|---|---:|---|---:|---:|---:|"]
    for name in [g for g in GROUPS if paired["groups"][g]["pairs"]] + ["all"]:
        mine = s["all"] if name == "all" else s["groups"][name]
        theirs = w["all"] if name == "all" else w["groups"][name]
        p = paired["all"] if name == "all" else paired["groups"][name]
        lines.append(f"| {name} | {p['pairs']} | {mine['landed']} of {mine['runs']} | {_ci(mine['ci95'])} | "
                     f"{theirs['landed']} of {theirs['runs']} | {_ci(theirs['ci95'])} | "
                     f"{p['landed_only_with_controller']} | {p['landed_only_without_controller']} | "
                     f"{p['mcnemar_exact_p']:.3g} |")
    everything = w["all"]
    lines += ["", "Landed with and without: each side's runs, with their Wilson intervals; pairs, only with, only "
              "without and McNemar's p: the runs flown both ways, pairs with an error row left out.",
              "", "Without the controller (all runs):", "",
              "- by outcome: " + ", ".join(f"{o.replace('_', ' ')} {n}" for o, n in everything["outcomes"].items()),
              f"- of its {everything['touchdowns']} touchdowns, the share missing each limit: "
              + ", ".join(f"{c} {_pct(everything['violation_rates'][c])}" for c in CONSTRAINTS),
              "- its failure, violation and error reasons by kind: "
              + (", ".join(f"{k} {n}" for k, n in reason_kinds(everything["reasons"]).items()) or "none")
              + " (each with its figures in summary.json, under without_controller)"]
    left_out = paired["all"]["error_pairs_left_out"]
    if left_out:
        lines += [f"- {left_out} pairs with an error row (either flight) are left out of the paired counts"]
    return lines


def reason_kinds(reasons):
    """Reasons ({text: runs}) counted by kind, most first: a failure's text without its
    figure ("stall: V = 149.9 kt below 150 kt" is "stall: V", "left the flight domain:
    |y| = 6002 ft above 6000 ft" is "left the flight domain: |y|"); a touchdown's missed
    limits ("sink rate, x") and the rest as they are."""
    kinds = Counter()
    for reason, n in reasons.items():
        kinds[reason.split(" = ")[0]] += n
    return dict(kinds.most_common())


def _ci(interval):
    lo, hi = interval
    return f"[{100 * lo:.1f}, {100 * hi:.1f}] %"


def write_report(out_dir, csv=False, progress=print, envelope=None):
    """Rebuild summary.json, summary.md and plots/*.png of the campaign in `out_dir` from
    its store (and results.csv with csv=True). Returns the summary dict. envelope: the
    campaign's envelope (its envelope.npz), if the caller has it loaded (the campaign
    does: loading 430 MB again took about 1 s of the quickstart campaign's 3 s report);
    else out_dir's envelope.npz is loaded. The summary's envelope_warnings are the
    envelope's values that did not converge (testbed.envelope.unconverged; None without
    an envelope file; one warning that says why where the file cannot be read)."""
    out_dir = Path(out_dir)
    with Store.open(out_dir / FILENAME) as store:
        rows, campaign = store.rows(), store.campaign()
        raw = _raw(campaign)
        compared = WITHOUT_CONTROLLER in tables_of(raw)
        without = store.rows(WITHOUT_CONTROLLER) if compared else None
        if csv:
            progress(f"wrote {store.export_csv(out_dir / 'results.csv')}")
            if compared:
                progress(f"wrote {store.export_csv(out_dir / 'results-without-controller.csv', WITHOUT_CONTROLLER)}")
    summary = summarize(rows, campaign, without)
    warnings = None  # no envelope file: not checked
    if envelope is None and (out_dir / "envelope.npz").is_file():
        try:
            envelope = load(out_dir / "envelope.npz")  # its arrays mapped, read where the plots need them
        except InputError as exc:  # the tables are rebuilt all the same, the slices left out
            warnings = [f"warning: {exc}; whether its values converged is not checked, and no envelope slice is drawn"]
    if envelope is not None:
        warnings = unconverged(envelope)
    # a value that did not converge makes every margin of the campaign suspect: said first
    summary["envelope_warnings"] = warnings
    _write_text(out_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    _write_text(out_dir / "summary.md", markdown(summary))
    plots = out_dir / "plots"
    plots.mkdir(exist_ok=True)
    for name, plot in PLOTS.items():
        plot(plots / f"{name}.png", rows, raw, out_dir, envelope)
    if without is not None:
        plot_with_and_without(plots / "with_and_without_controller.png", summary)
    count = len(PLOTS) + (without is not None)
    progress(f"wrote {out_dir / 'summary.json'}, {out_dir / 'summary.md'} and {count} plots in {plots}")
    return summary


def _write_text(path, text):
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


# Plots ---------------------------------------------------------------------------------------

def _figure(ncols=1, width_in=6.4):
    from matplotlib.figure import Figure  # Agg canvas by default: no display, no pyplot state
    fig = Figure(figsize=(width_in * ncols, 4.8), layout="constrained")
    axes = fig.subplots(1, ncols)
    return fig, axes


def _touched(rows):
    return [r for r in rows if r["td_x_ft"] is not None]


def plot_dispersion(path, rows, raw, _out_dir, _envelope):
    """Touchdown points in the runway frame over the touchdown box (x along, y right)."""
    t = raw["touchdown"]
    fig, ax = _figure()
    bx, by = t["half_length_ft"], t["half_width_ft"]
    ax.fill([-bx, bx, bx, -bx], [-by, -by, by, by], color="tab:green", alpha=0.15, label="touchdown box")
    touched = _touched(rows)
    for landed, colour, label in ((1, "tab:green", "landed"), (0, "tab:red", "violation")):
        pts = [(r["td_x_ft"], r["td_y_ft"]) for r in touched if (r["landed"] or 0) == landed]
        if pts:
            x, y = np.array(pts).T
            ax.scatter(x, y, s=14, color=colour, label=f"{label} ({len(pts)})")
    ax.set_xlabel("x along the runway from the threshold (ft)")
    ax.set_ylabel("y right of the centreline (ft)")
    ax.set_title(f"touchdown dispersion ({len(touched)} of {len(rows)} runs touched down)")
    ax.invert_yaxis()  # y to the right, seen from above with x pointing right
    ax.legend(loc="best", fontsize="small")
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=100)


def plot_histograms(path, rows, raw, _out_dir, _envelope):
    """Sink rate and touchdown airspeed, with the limits."""
    t = raw["touchdown"]
    fig, (a1, a2) = _figure(2)
    touched = _touched(rows)
    sink = [r["td_sink_fps"] for r in touched]
    speed = [r["td_speed_fps"] / FPS_PER_KT for r in touched]
    for ax, values, limits, label in ((a1, sink, [t["max_sink_fps"]], "sink rate at touchdown (ft/s)"),
                                      (a2, speed, [t["min_speed_kt"], t["max_speed_kt"]], "airspeed at touchdown (kt)")):
        if values:
            ax.hist(values, bins=min(30, max(5, len(values) // 3)), color="tab:blue", alpha=0.8)
        for lim in limits:
            ax.axvline(lim, color="tab:red", linestyle="--", label=f"limit {lim:g}")
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
        ax.legend(fontsize="small")
        ax.grid(alpha=0.3)
    fig.suptitle(f"{len(touched)} touchdowns")
    fig.savefig(path, dpi=100)


def plot_success_margin(path, rows, raw, _out_dir, _envelope):
    """Each run's outcome (landed 1, not 0) against its initial envelope margin, with the
    success rate in margin bins."""
    fig, ax = _figure()
    pts = [(r["margin0"], r["landed"] or 0) for r in rows if r["margin0"] is not None and math.isfinite(r["margin0"])]
    if pts:
        m, ok = np.array(pts, dtype=float).T
        jitter = np.random.default_rng(0).uniform(-0.03, 0.03, len(ok))
        ax.scatter(m, ok + jitter, s=10, color=np.where(ok > 0, "tab:green", "tab:red"), alpha=0.6, label="runs")
        edges = np.linspace(m.min(), m.max(), min(10, max(2, len(m) // 5)) + 1)
        idx = np.clip(np.searchsorted(edges, m, side="right") - 1, 0, len(edges) - 2)
        centres, rates = [], []
        for b in range(len(edges) - 1):
            sel = idx == b
            if sel.any():
                centres.append(0.5 * (edges[b] + edges[b + 1]))
                rates.append(ok[sel].mean())
        ax.plot(centres, rates, "o-", color="black", label="success rate per bin")
    ax.axvline(0.0, color="gray", linestyle=":", label="envelope boundary")
    ax.axvline(raw["initial"]["margin"], color="tab:purple", linestyle="--", label="initial margin")
    ax.set_xlabel("initial envelope margin (dimensionless, positive inside)")
    ax.set_ylabel("landed")
    ax.set_ylim(-0.1, 1.1)
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=100)


def read_track(mcap_path):
    """(t, h, x, y) arrays (s, ft) of a run's /state channel in its MCAP log."""
    from mcap.reader import make_reader
    t, h, x, y = [], [], [], []
    with open(mcap_path, "rb") as f:
        for _schema, _channel, message in make_reader(f).iter_messages(topics=["/state"]):
            m = json.loads(message.data)
            t.append(m["t"]), h.append(m["h_ft"]), x.append(m["x_ft"]), y.append(m["y_ft"])
    return np.array(t), np.array(h), np.array(x), np.array(y)


def _slow_slice(envelope, h_ft, psi_rad, x_ft, y_ft):
    """The slow envelope's margin (positive inside; testbed.slow_slices) on the (x, y) mesh
    at one h and psi."""
    X, Y = np.meshgrid(x_ft, y_ft)
    states = np.zeros((X.size, 6))
    states[:, 0], states[:, 1], states[:, 2], states[:, 5] = h_ft, X.ravel(), Y.ravel(), psi_rad
    return X, Y, slow_margins(envelope, states).reshape(X.shape)


def _profile_slice(envelope, x_ft, h_ft):
    """The slow envelope's margin on the (x, h) mesh at y = 0, psi = 0."""
    X, H = np.meshgrid(x_ft, h_ft)
    states = np.zeros((X.size, 6))
    states[:, 0], states[:, 1] = H.ravel(), X.ravel()
    return X, H, slow_margins(envelope, states).reshape(X.shape)


def envelope_profile_strips(envelope, domain, n=121):
    """The boundary of the slow envelope's (x, h) slice at y = 0, psi = 0 as line strips
    of (h, x, y) points (ft), for the rerun recording; `domain` is [flight_domain] in
    file units."""
    import contourpy
    xs = np.linspace(domain["min_x_ft"], domain["max_x_ft"], n)
    hs = np.linspace(0.0, domain["max_altitude_ft"], n)
    X, H, M = _profile_slice(envelope, xs, hs)
    lines = contourpy.contour_generator(X, H, np.where(np.isfinite(M), M, -1.0)).lines(0.0)
    return [np.column_stack([line[:, 1], line[:, 0], np.zeros(len(line))]) for line in lines if len(line) > 1] or None


def plot_trajectories(path, rows, raw, out_dir, env):
    """Ground tracks over the slow envelope's (x, y) slice at the median start height and
    psi = 0, and height profiles over its (x, h) slice at y = 0, psi = 0; green where the
    run landed, red where not. Only runs with an MCAP log are drawn. env: the campaign's
    envelope (None: no slices)."""
    d = raw["flight_domain"]
    fig, (a1, a2) = _figure(2)
    h_slice = float(np.median([r["h0_ft"] for r in rows])) if rows else 0.5 * d["max_altitude_ft"]
    if env is not None:
        xs = np.linspace(d["min_x_ft"], d["max_x_ft"], 161)
        ys = np.linspace(-d["max_abs_y_ft"], d["max_abs_y_ft"], 121)
        hs = np.linspace(0.0, d["max_altitude_ft"], 121)
        for ax, (A, B, M) in ((a1, _slow_slice(env, h_slice, 0.0, xs, ys)), (a2, _profile_slice(env, xs, hs))):
            M = np.where(np.isfinite(M), M, -1.0)
            if M.max() > 0:
                ax.contourf(A, B, M, levels=[0.0, np.inf], colors=["tab:purple"], alpha=0.15)
                ax.contour(A, B, M, levels=[0.0], colors=["tab:purple"], linewidths=1.0)
    drawn = 0
    for r in rows[:MAX_TRACKS]:
        mcap = out_dir / "runs" / f"run-{r['run_index']}.mcap"
        if not mcap.is_file():
            continue
        _t, h, x, y = read_track(mcap)
        colour = "tab:green" if r["landed"] else "tab:red"
        a1.plot(x, y, color=colour, linewidth=0.7, alpha=0.7)
        a2.plot(x, h, color=colour, linewidth=0.7, alpha=0.7)
        drawn += 1
    t = raw["touchdown"]
    a1.fill([-t["half_length_ft"], t["half_length_ft"], t["half_length_ft"], -t["half_length_ft"]],
            [-t["half_width_ft"], -t["half_width_ft"], t["half_width_ft"], t["half_width_ft"]], color="black")
    a1.set_xlabel("x (ft)"), a1.set_ylabel("y right (ft)"), a1.invert_yaxis()
    a1.set_title(f"ground tracks; envelope (purple) at h = {h_slice:.0f} ft, heading 0", fontsize="medium")
    a2.set_xlabel("x (ft)"), a2.set_ylabel("h (ft)")
    a2.set_title("height profiles; envelope (purple) at y = 0, heading 0", fontsize="medium")
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
    fig.suptitle(f"{drawn} trajectories (slices of the slow envelope (h, x, y, psi))")
    fig.savefig(path, dpi=100)


def plot_with_and_without(path, summary):
    """The success rate with its 95 % interval per start group and over all, with the
    controller and without it (the summary's groups and without_controller)."""
    fig, ax = _figure()
    names = [g for g in GROUPS if summary["groups"][g]["runs"]] + ["all"]
    arms = (("with the controller", summary, "tab:green", -0.17),
            ("without the controller", summary["without_controller"], "tab:red", 0.17))
    for label, part, colour, shift in arms:
        stats = [part["all"] if n == "all" else part["groups"][n] for n in names]
        at = [i + shift for i, st in enumerate(stats) if st["runs"]]
        rate = [st["success_rate"] for st in stats if st["runs"]]
        low = [st["success_rate"] - st["ci95"][0] for st in stats if st["runs"]]
        high = [st["ci95"][1] - st["success_rate"] for st in stats if st["runs"]]
        ax.bar(at, rate, width=0.32, color=colour, alpha=0.7, label=label)
        ax.errorbar(at, rate, yerr=[low, high], fmt="none", ecolor="black", capsize=3)
    paired = summary["paired"]
    ax.set_xticks(range(len(names)), [f"{n}\n({(paired['all'] if n == 'all' else paired['groups'][n])['pairs']} pairs)"
                                      for n in names])
    ax.set_ylabel("landed within every constraint (95 % Wilson interval)")
    ax.set_ylim(0.0, 1.05)
    ax.set_title(f"paired: the same starts, winds and nominal commands ({summary['paired']['all']['pairs']} pairs)")
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3, axis="y")
    fig.savefig(path, dpi=100)


PLOTS = {"dispersion": plot_dispersion, "touchdown_histograms": plot_histograms,
         "success_vs_margin": plot_success_margin, "trajectories": plot_trajectories}


def cli(args):
    """`glideback report DIR [--csv]`: rebuild the report, print summary.md."""
    write_report(args.dir, csv=args.csv, progress=lambda line: print(line, file=sys.stderr))
    print((Path(args.dir) / "summary.md").read_text(encoding="utf-8"))
    return 0
