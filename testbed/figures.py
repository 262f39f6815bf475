"""PNG figures of the envelope (matplotlib, Agg, no pyplot state): the fast safe set (the
paper's Fig. 4 analogue), the slow safe set in (h, x, y) at psi = 0 (Figs. 5 and 6), the
6D-versus-decomposition comparison and the grid-convergence plot.

Sets are drawn from the value functions' own interpolants, sampled on regular physical
grids (ft, kt, deg for the axes), so the stretched grids show at their true scale.
"""

import matplotlib

matplotlib.use("Agg")
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import numpy as np  # noqa: E402

from testbed.slow_slices import slow_margins  # noqa: E402
from testbed.units import DEG_PER_RAD, FPS_PER_KT  # noqa: E402

SAMPLES = 120
CATEGORIES = ("not compared", "both inside", "both outside", "only 6D inside", "only decomposition inside")
CATEGORY_COLOURS = ("#ffffff", "#4daf4a", "#d9d9d9", "#e41a1c", "#377eb8")


def _states(n, **columns):
    """(n, 6) states (h, x, y, V, gamma, psi) with the given columns, zero elsewhere."""
    s = np.zeros((n, 6))
    for k, name in enumerate(("h", "x", "y", "V", "gamma", "psi")):
        if name in columns:
            s[:, k] = np.ravel(columns[name])
    return s


def fast_inside(env, h, v, gamma):
    """Whether (h ft, V ft/s, gamma rad) arrays of one shape are in the fast safe set."""
    g = env.grid_state(_states(np.size(h), h=h, V=v, gamma=gamma), gamma=True)[:, [0, 3, 4]]
    return np.asarray(env.fast.contains(g)).reshape(np.shape(h))


def slow_inside(env, h, x, y, psi=0.0):
    """Whether (h, x, y ft) arrays of one shape are in the slow safe set at heading psi (rad)
    (testbed.slow_slices: for the energy-aware value, at some airspeed)."""
    margins = slow_margins(env, _states(np.size(h), h=h, x=x, y=y, psi=np.full(np.size(h), psi)))
    return (margins >= 0.0).reshape(np.shape(h))


def fast_safe_set(env, problem, path, altitudes_ft=None):
    """The safe (V, gamma) region at several altitudes (ft; default five between the runway
    and the ceiling)."""
    domain = problem.domain
    ceiling = domain.max_altitude_ft
    altitudes_ft = altitudes_ft or [0.02 * ceiling, 0.1 * ceiling, 0.3 * ceiling, 0.6 * ceiling, 0.95 * ceiling]
    v = np.linspace(domain.min_speed_fps, domain.max_speed_fps, SAMPLES)
    g = np.linspace(domain.min_gamma_rad, domain.max_gamma_rad, SAMPLES)
    vv, gg = np.meshgrid(v, g, indexing="ij")
    fig = Figure(figsize=(3.2 * len(altitudes_ft), 3.6), layout="constrained")
    axes = fig.subplots(1, len(altitudes_ft), sharey=True, squeeze=False)[0]
    for ax, h in zip(axes, altitudes_ft):
        inside = fast_inside(env, np.full(vv.shape, h), vv, gg)
        ax.contourf(vv / FPS_PER_KT, gg * DEG_PER_RAD, inside.astype(float), levels=[0.5, 1.5], colors=["#4daf4a"])
        ax.set_title(f"h = {h:,.0f} ft ({100 * inside.mean():.0f} %)")
        ax.set_xlabel("V (kt)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("gamma (deg)")
    fig.suptitle(f"fast safe set (h, V, gamma), {env.formulation}: safe (V, gamma) per altitude")
    fig.savefig(path, dpi=110)


def slow_safe_set(env, problem, path, title, compare=None):
    """The slow safe set at psi = 0: its boundary in (h, x, y) and (x, y) slices at three
    altitudes; compare (another envelope, e.g. the calm one) is drawn dashed on the slices."""
    domain, t = problem.domain, problem.touchdown
    ceiling = domain.max_altitude_ft
    h = np.linspace(0.0, ceiling, 40)
    x = np.linspace(domain.min_x_ft, domain.max_x_ft, 60)
    y = np.linspace(-domain.max_abs_y_ft, domain.max_abs_y_ft, 40)
    hh, xx, yy = np.meshgrid(h, x, y, indexing="ij")
    inside = slow_inside(env, hh, xx, yy)
    shell = inside & ~_interior(inside)
    fig = Figure(figsize=(15, 4.4), layout="constrained")
    ax3 = fig.add_subplot(1, 4, 1, projection="3d")
    ax3.scatter(xx[shell], yy[shell], hh[shell], c=hh[shell], s=2, cmap="viridis", depthshade=False)
    ax3.set(xlabel="x (ft)", ylabel="y (ft)", zlabel="h (ft)", xlim=(x[0], x[-1]), ylim=(y[0], y[-1]),
            zlim=(0, ceiling), title="boundary at psi = 0")
    xs, ys = np.meshgrid(np.linspace(x[0], x[-1], SAMPLES), np.linspace(y[0], y[-1], SAMPLES), indexing="ij")
    for k, level in enumerate((0.05 * ceiling, 0.3 * ceiling, 0.7 * ceiling)):
        ax = fig.add_subplot(1, 4, k + 2)
        here = slow_inside(env, np.full(xs.shape, level), xs, ys)
        ax.contourf(xs, ys, here.astype(float), levels=[0.5, 1.5], colors=["#4daf4a"])
        if compare is not None:
            other = slow_inside(compare, np.full(xs.shape, level), xs, ys).astype(float)
            if 0 < other.mean() < 1:
                ax.contour(xs, ys, other, levels=[0.5], colors="k", linestyles="--", linewidths=1)
        ax.plot(t.x_half_ft * np.array([-1, 1, 1, -1, -1]), t.y_half_ft * np.array([-1, -1, 1, 1, -1]), "r-", lw=1)
        ax.set(xlabel="x (ft)", ylabel="y (ft)", title=f"h = {level:,.0f} ft ({100 * here.mean():.0f} %)")
        ax.grid(alpha=0.3)
    note = "; dashed: without wind" if compare is not None else ""
    fig.suptitle(f"slow safe set (h, x, y) at psi = 0, {title}{note}; red: touchdown box")
    fig.savefig(path, dpi=110)


def _interior(mask):
    """Nodes of a 3D boolean array whose six neighbours are all set (edges count as unset)."""
    padded = np.pad(mask, 1, constant_values=False)
    out = padded[1:-1, 1:-1, 1:-1].copy()
    for axis in range(3):
        for shift in (-1, 1):
            out &= np.roll(padded, shift, axis=axis)[1:-1, 1:-1, 1:-1]
    return out


def sixd_comparison(categories, nodes, path):
    """Where the 6D check and the decomposition differ: categories (int8 array of the 6D
    grid's shape, indices into CATEGORIES) on two slices through the (V, gamma) pair and
    the (h, x) pair with the most disagreements, at y and psi nearest 0. nodes: the
    physical node coordinates per axis (ft, ft, ft, ft/s, rad, rad)."""
    keep = [np.flatnonzero((categories != 0).any(axis=tuple(j for j in range(6) if j != k))) for k in range(6)]
    if any(k.size == 0 for k in keep):
        keep = [np.arange(n) for n in categories.shape]
    categories = categories[np.ix_(*keep)]  # the compared box only: the padding nodes lie far out
    h, x, y, v, g, p = (np.asarray(a)[k] for a, k in zip(nodes, keep))
    iy, ip = int(np.argmin(np.abs(y))), int(np.argmin(np.abs(p)))
    plane = categories[:, :, iy, :, :, ip]  # (h, x, V, gamma)
    differ = plane >= 3
    iv, ig = np.unravel_index(np.argmax(differ.sum(axis=(0, 1))), differ.shape[2:])
    ih, ix = np.unravel_index(np.argmax(differ.sum(axis=(2, 3))), differ.shape[:2])
    cmap = ListedColormap(CATEGORY_COLOURS)
    fig = Figure(figsize=(12, 4.6), layout="constrained")
    a, b = fig.subplots(1, 2)
    a.pcolormesh(x, h, plane[:, :, iv, ig], cmap=cmap, vmin=-0.5, vmax=4.5, shading="nearest")
    a.set(xlabel="x (ft)", ylabel="h (ft)",
          title=f"V = {v[iv] / FPS_PER_KT:.0f} kt, gamma = {g[ig] * DEG_PER_RAD:.1f} deg, y = {y[iy]:.0f} ft, "
                f"psi = {p[ip] * DEG_PER_RAD:.0f} deg")
    mesh = b.pcolormesh(v / FPS_PER_KT, g * DEG_PER_RAD, plane[ih, ix].T, cmap=cmap, vmin=-0.5, vmax=4.5,
                        shading="nearest")
    b.set(xlabel="V (kt)", ylabel="gamma (deg)", title=f"h = {h[ih]:,.0f} ft, x = {x[ix]:,.0f} ft, y = {y[iy]:.0f} ft")
    bar = fig.colorbar(mesh, ax=[a, b], ticks=range(len(CATEGORIES)))
    bar.ax.set_yticklabels(CATEGORIES)
    fig.suptitle("6D reach-avoid against the two-time-scale decomposition, on the 6D grid's nodes")
    fig.savefig(path, dpi=110)


def convergence_plot(rows, path):
    """Safe volume share against points per axis (the geometric mean of the grid's counts,
    for grids that are not cubic), one panel per problem."""
    fig = Figure(figsize=(9, 3.8), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, name in zip(axes, ("fast", "slow")):
        mine = [r for r in rows if r["problem"] == name]
        ax.plot([np.prod(r["grid"]) ** (1.0 / len(r["grid"])) for r in mine], [r["volume"] for r in mine], "o-")
        ax.set(xlabel="points per axis (geometric mean)", ylabel="safe share of the flight domain (physical volume)",
               title=f"{name} problem")
        ax.grid(alpha=0.3)
    fig.savefig(path, dpi=110)
