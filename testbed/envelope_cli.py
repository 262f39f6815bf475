"""`glideback envelope SCENARIO.toml`: compute (or load from the cache) the envelope, copy
it to DIR/envelope.npz, draw its figures, compare it with the 6D check when the scenario
has one, and optionally run the grid-convergence study.

The cache is $GLIDEBACK_CACHE, else ~/.cache/glideback. The figures without wind come from
a second envelope of the same problem with a zero wind profile (and no 6D check), cached
like the first.
"""

import dataclasses
import re
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from testbed import convergence, envelope, scenario, slow_slices
from testbed.errors import InputError
from testbed.winds import WindProfile

SIXD_AXES = ("h", "x", "y", "V", "gamma", "psi")


class Progress:
    """The progress callback: every message with the wall time since the start. The
    solver's periodic updates ("  fast: 12.0 s simulated, ...") rewrite one line in place
    on a terminal, so it reads as a live progress line; elsewhere every line is kept."""

    _UPDATE = re.compile(r"^  [^ :]+: .* s simulated")

    def __init__(self, stream=None):
        self.stream, self.start = stream or sys.stdout, time.perf_counter()
        self._open = False  # an update line is on screen, not yet ended

    def __call__(self, message):
        line = f"[{time.perf_counter() - self.start:8.1f} s] {message}"
        if self.stream.isatty() and self._UPDATE.match(message):
            self.stream.write("\r" + line.ljust(100))
            self._open = True
        else:
            self.close()
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self):
        """End a pending in-place line."""
        if self._open:
            self.stream.write("\n")
            self._open = False


def calm(problem):
    """The same problem with zero wind everywhere and no 6D check."""
    zero = np.zeros_like(problem.wind.altitude_ft)
    wind = WindProfile(problem.wind.altitude_ft, zero, zero, zero, zero, source="zero wind")
    return dataclasses.replace(problem, wind=wind, spec=dict(problem.spec, sixd_grid=[]))


def compare_sixd(env, problem):
    """Categories (int8, the 6D grid's shape, indices into figures.CATEGORIES) of every 6D
    node: not compared (outside the 6D check's flight domain or off a grid), both inside,
    both outside, only 6D inside, only the decomposition inside; and the node coordinates."""
    grid = env.sixd.grid
    nodes = [np.ravel(a) for a in envelope.physical_mesh(grid, envelope.stretches(problem, SIXD_AXES, True))]
    ranges = convergence.domain_ranges(problem, SIXD_AXES)
    ranges = ((0.0, problem.spec["sixd_max_altitude_ft"]),) + ranges[1:]
    in_domain = [np.ones(n.size, bool) if r is None else (n >= r[0]) & (n <= r[1]) for n, r in zip(nodes, ranges)]
    sixd = convergence.safe_nodes(env.sixd)
    categories = np.zeros(grid.shape, np.int8)
    rest = np.meshgrid(*nodes[1:], indexing="ij")
    rest_ok = np.logical_and.reduce(np.meshgrid(*in_domain[1:], indexing="ij")).ravel()
    for i, h in enumerate(nodes[0]):  # one h layer at a time: (n, 6) for the whole grid is large
        if not in_domain[0][i]:
            continue
        states = np.column_stack([np.full(rest_ok.size, h)] + [a.ravel() for a in rest])
        margin = env.margin(states)
        ok = rest_ok & np.isfinite(margin)
        decomposition, direct = margin >= 0.0, sixd[i].ravel()
        layer = np.select([direct & decomposition, ~direct & ~decomposition, direct], [1, 2, 3], 4)
        categories[i] = np.where(ok, layer, 0).reshape(grid.shape[1:])
    return categories, nodes


def _sixd_table(categories):
    from testbed.figures import CATEGORIES
    counts = np.bincount(categories.ravel(), minlength=len(CATEGORIES))
    compared = counts[1:].sum()
    lines = [(f"6D check against the decomposition on {compared:,} of the 6D grid's {categories.size:,} nodes "
              "(those inside the 6D check's flight domain):"), "", "| nodes | count | share |", "|---|---|---|"]
    for name, n in zip(CATEGORIES[1:], counts[1:]):
        lines.append(f"| {name} | {n:,} | {n / max(compared, 1):.4f} |")
    lines.append(f"| agree | {counts[1] + counts[2]:,} | {(counts[1] + counts[2]) / max(compared, 1):.4f} |")
    return "\n".join(lines) + "\n"


def _envelope(problem, progress, label):
    progress(f"{label} envelope ({problem.spec['formulation']})")
    env, path, loaded = envelope.compute_or_load(problem, envelope.cache_dir(), progress)
    t = env.meta.get("timings", {})
    stages = ", ".join(f"{k[:-2]} {v:.1f} s" for k, v in t.items())
    progress(f"  {'loaded from the cache' if loaded else 'computed'}: {path} (solve times {stages}"
             f"{', when it was computed' if loaded else ''})")
    return env, path, loaded


def default_out(name):
    """`glideback envelope`'s default folder, runs/<name>-envelope: beside the campaign's
    runs/<name>, not in it (a campaign refuses a folder that holds anything but itself)."""
    return Path("runs") / f"{name}-envelope"


def run(args):
    """The command: args from testbed.cli (scenario, out, convergence, fast_sizes,
    slow_sizes as comma-separated text, no_figures). Returns the exit status."""
    fast_sizes, slow_sizes = grid_sizes(args.fast_sizes, "--fast-sizes", 3), grid_sizes(args.slow_sizes, "--slow-sizes", 4)
    scn = scenario.load(args.scenario)
    problem = envelope.Problem.from_scenario(scn)
    out = Path(args.out) if args.out else default_out(scn.name)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{out}: cannot create the output directory ({exc.strerror})") from None
    progress = Progress()
    try:
        return _run(args, scn, problem, out, progress, fast_sizes, slow_sizes)
    finally:
        progress.close()


def _run(args, scn, problem, out, progress, fast_sizes, slow_sizes):
    from testbed import figures  # matplotlib only when needed

    env, path, _loaded = _envelope(problem, progress, f"{scn.name}:")
    copy = out / "envelope.npz"
    # a new file renamed into place, never a rewrite of the old one: a campaign's
    # envelope.npz is a hard link to the cache's file, which a rewrite would change too
    part = copy.with_name(copy.name + ".part")
    shutil.copyfile(path, part)
    part.replace(copy)
    written = [copy]
    shares = {"fast (h, V, gamma)": convergence.safe_volume(problem, env.fast, convergence.FAST_AXES),
              "slow (h, x, y, psi)": slow_slices.safe_share(env, problem)}
    if not args.no_figures:
        calm_problem = calm(problem)
        calm_env, _p, _l = _envelope(calm_problem, progress, "without wind:")
        shares["slow without wind"] = slow_slices.safe_share(calm_env, calm_problem)
        started = time.perf_counter()
        progress("figures ...")
        sigmas = problem.wind_bound_sigmas
        for name, draw in (("fast_safe_set.png", lambda p: figures.fast_safe_set(env, problem, p)),
                           ("slow_safe_set_calm.png", lambda p: figures.slow_safe_set(
                               calm_env, problem, p, "without wind")),
                           ("slow_safe_set_wind.png", lambda p: figures.slow_safe_set(
                               env, problem, p, f"wind bound mean +/- {sigmas:g} sigma", compare=calm_env))):
            draw(out / name)
            written.append(out / name)
        progress(f"  figures drawn in {time.perf_counter() - started:.1f} s")
    if env.sixd is not None:
        progress("6D check against the decomposition ...")
        categories, nodes = compare_sixd(env, problem)
        text = _sixd_table(categories)
        (out / "sixd_comparison.md").write_text(text)
        written.append(out / "sixd_comparison.md")
        if not args.no_figures:
            figures.sixd_comparison(categories, nodes, out / "sixd_comparison.png")
            written.append(out / "sixd_comparison.png")
        progress("  compared")
        print(text)
    if args.convergence:
        rows = convergence.study(problem, envelope.cache_dir(), fast_sizes, slow_sizes, progress)
        text = convergence.table(rows)
        (out / "convergence.md").write_text(f"Grid convergence of {scn.source}\n\n{text}")
        written.append(out / "convergence.md")
        if not args.no_figures:
            figures.convergence_plot(rows, out / "convergence.png")
            written.append(out / "convergence.png")
        print(text)
    progress.close()
    print(f"envelope {scn.name} ({env.formulation}), fast grid {env.fast.grid.shape}, slow grid {env.slow.grid.shape}"
          + (f", 6D grid {env.sixd.grid.shape}" if env.sixd is not None else ""))
    print("safe set, share of the physical volume of its flight domain: "
          + ", ".join(f"{k} {v:.4f}" for k, v in shares.items()))
    print("solve times: " + ", ".join(f"{k[:-2]} {v:.1f} s" for k, v in env.meta.get("timings", {}).items()))
    print(f"total wall time {time.perf_counter() - progress.start:.1f} s")
    for p in written:
        print(f"wrote {p}")
    return 0


def grid_sizes(text, option, ndim):
    """Grid sizes from comma-separated text given to `option`: each either points per axis
    (an int) or a shape of ndim counts joined by x ("31x51x37x72": a grid that is not
    cubic, as the slow problem's must be), every count at least 8 (the scenario's own
    minimum)."""
    values = []
    for item in (v.strip() for v in text.split(",")):
        if not item:
            continue
        try:
            counts = tuple(int(c) for c in item.split("x"))
        except ValueError:
            counts = ()
        if len(counts) not in (1, ndim) or min(counts, default=0) < 8:
            values = []
            break
        values.append(counts[0] if len(counts) == 1 else counts)
    if not values:
        raise InputError(f"{option} {text!r}: expected comma-separated grid sizes, each points per axis or "
                         f"{ndim} counts joined by x, every count at least 8")
    return values
