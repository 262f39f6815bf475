"""rerun recording (.rrd) of one flight or of a whole campaign, and the viewer launcher.

rerun's 3D view is right-handed and the runway frame (x forward, y right, h up) is not,
so positions are drawn at rerun (X, Y, Z) = (x, -y, h), declared RIGHT_HAND_Z_UP: X along
the runway in the landing direction, Y to the left, Z up. The picture is the real one,
not a mirror image; only the numbers on the Y axis change sign.
Lengths stay in ft; plotted angles are in degrees, speeds in kt, for people reading them.

Entities: static `world/runway`, `world/touchdown_box`, `world/envelope_slice`; per run k
(`metadata["run_index"]`, else its position in the campaign; `k-without-controller` for a
run flown again with the controller off, testbed.store.run_name) under `runs/{k}/`:
`trajectory` (static line strips, orange where the safety controller intervened),
`vehicle` (pose on the `sim_time` timeline: the wind axes from psi, gamma and bank),
`vehicle/velocity` (an arrow along them: the air-relative velocity), `vehicle/body` (a
box of the LGBB's length, span and a nominal height, pitched from the wind axes by alpha
on the timeline, so it shows the body's attitude; sideslip not drawn), the
time series h_ft, V_kt, gamma_deg, alpha_deg, alpha_cmd_deg, bank_deg, bank_cmd_deg,
margin, intervening (0/1), `events` (text log) and `metadata` (static JSON text). All
time-varying data is sent in columns (`send_columns`) on `sim_time` (s).

Files: as with the MCAP logs, data goes to `<path>.part`, renamed to `path` on a clean
close, or finalized as `<stem>.interrupted.rrd` if the `with` block raised.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from testbed.errors import InputError
from testbed.record import decimated_rows, sim_time_ns
from testbed.store import RUNS, run_name
from testbed.units import DEG_PER_RAD, FPS_PER_KT

TIMELINE = "sim_time"
RUNWAY_LENGTH_FT = 15000.0
RUNWAY_WIDTH_FT = 300.0
VEHICLE_HALF_SIZE_FT = (31.25, 15.375, 5.0)  # LGBB: length 62.5 ft, span 30.75 ft
ARROW_FT = 300.0
NOMINAL_RGB = (70, 130, 230)
INTERVENING_RGB = (245, 130, 30)

# Time-series entity: (plot title, values from a record in display units).
SERIES = {
    "h_ft": ("h (ft)", lambda r: r.state[:, 0]),
    "V_kt": ("V (kt)", lambda r: r.state[:, 3] / FPS_PER_KT),
    "gamma_deg": ("gamma (deg)", lambda r: r.state[:, 4] * DEG_PER_RAD),
    "alpha_deg": ("alpha (deg)", lambda r: r.alpha * DEG_PER_RAD),
    "alpha_cmd_deg": ("alpha (deg)", lambda r: r.alpha_cmd * DEG_PER_RAD),
    "bank_deg": ("bank (deg)", lambda r: r.bank * DEG_PER_RAD),
    "bank_cmd_deg": ("bank (deg)", lambda r: r.bank_cmd * DEG_PER_RAD),
    "margin": ("envelope margin", lambda r: r.margin),
    "intervening": ("intervening", lambda r: r.intervening.astype(float)),
}


def to_view(h, x, y):
    """Runway-frame coordinates (ft) to rerun's right-handed (x, -y, h), shape (n, 3)."""
    return np.column_stack([np.asarray(x, float), -np.asarray(y, float), np.asarray(h, float)])


def wind_axes_quaternion(psi, gamma, bank):
    """Quaternions (n, 4), xyzw, rotating the wind axes (forward, left, up) into rerun's
    frame: heading psi (rad, positive right), air-path angle gamma (rad, positive up),
    wind-axis bank (rad, positive right wing down). Rz(-psi) Ry(-gamma) Rx(bank)."""
    a, b, c = -0.5 * np.asarray(psi, float), -0.5 * np.asarray(gamma, float), 0.5 * np.asarray(bank, float)
    cz, sz, cy, sy, cx, sx = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    return np.column_stack([cz * cy * sx - sz * sy * cx, cz * sy * cx + sz * cy * sx,
                            sz * cy * cx - cz * sy * sx, cz * cy * cx + sz * sy * sx])


def pitch_quaternion(alpha):
    """Quaternions (n, 4), xyzw, rotating the body axes (forward, left, up) into the wind
    axes: nose up by the angle of attack alpha (rad) about their lateral axis, Ry(-alpha)
    (sideslip taken as zero, as the point mass flies)."""
    half = -0.5 * np.asarray(alpha, float)
    zero = np.zeros_like(half)
    return np.column_stack([zero, np.sin(half), zero, np.cos(half)])


class RerunCampaignLog:
    """One .rrd for a campaign: `add(record)` logs one run at a time, `close()` (or
    leaving the `with` block) writes the default layout and finalizes the file.

    runway_box_ft: half-size of the touchdown box in x and y (ft). envelope_slice:
    optional points (m, 3), or a sequence of line strips (m_i, 3), with columns (h, x, y)
    in the runway frame (ft), the state's order. every: each run's rows are decimated to
    every `every`-th (row indices 0, every, 2 every, ..., and always the last, the final
    sample), as its MCAP log is ([logging] every_steps); events are all logged.
    recording_id: rerun's recording id (default a fresh one); the files of one campaign
    share theirs, so that the viewer opening them together shows one recording."""

    def __init__(self, path, runway_box_ft=100.0, envelope_slice=None, every=1, recording_id=None):
        if int(every) != every or every < 1:
            raise ValueError(f"every must be a positive integer, got {every!r}")
        self.every = int(every)
        self.path = Path(path)
        self.part_path = self.path.with_name(self.path.name + ".part")
        self.interrupted_path = self.path.with_name(f"{self.path.stem}.interrupted{self.path.suffix}")
        for stale in (self.path, self.interrupted_path):
            stale.unlink(missing_ok=True)
        self.runs = []
        self._rec = rr.RecordingStream(application_id="glideback", recording_id=recording_id)
        self._closed = False
        try:
            self._rec.save(self.part_path)
            self._rec.send_recording_name(self.path.stem if recording_id is None else "campaign")
            self._log_world(float(runway_box_ft), envelope_slice)
        except BaseException:  # e.g. SIGTERM: a recording not begun leaves no file, not a stub .part
            self._closed = True
            self._rec.disconnect()
            self.part_path.unlink(missing_ok=True)
            raise

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(error=exc)
        return False

    def _log_world(self, box_ft, envelope_slice):
        rec = self._rec
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("world/runway", rr.Boxes3D(
            centers=[(0.5 * RUNWAY_LENGTH_FT, 0.0, -0.5)], half_sizes=[(0.5 * RUNWAY_LENGTH_FT, 0.5 * RUNWAY_WIDTH_FT, 0.5)],
            colors=[(90, 90, 90)], fill_mode="solid", labels=["runway"]), static=True)
        rec.log("world/touchdown_box", rr.Boxes3D(
            centers=[(0.0, 0.0, 0.0)], half_sizes=[(box_ft, box_ft, 1.0)], colors=[(40, 200, 80)],
            labels=[f"touchdown box +/-{box_ft:g} ft"]), static=True)
        if envelope_slice is None:
            return
        try:
            points = np.asarray(envelope_slice, dtype=float)
        except ValueError:  # ragged: line strips of different lengths
            points = None
        if points is not None and points.ndim == 2 and points.shape[1] == 3:
            rec.log("world/envelope_slice", rr.Points3D(to_view(*points.T), colors=[(200, 60, 200)], radii=[20.0]), static=True)
            return
        strips = [np.asarray(s, dtype=float) for s in envelope_slice]
        if any(s.ndim != 2 or s.shape[1] != 3 for s in strips):
            raise InputError("envelope_slice must be points (m, 3) or line strips (m_i, 3) with columns (h, x, y) in ft")
        rec.log("world/envelope_slice", rr.LineStrips3D([to_view(*s.T) for s in strips], colors=[(200, 60, 200)]), static=True)

    def add(self, record):
        """Log one run (a FlightRecord, finished or not, or a FlightData) under
        runs/{run_index}/ (runs/{run_index}-without-controller/ for a run of that table)."""
        if self._closed:
            raise RuntimeError(f"{self.path}: RerunCampaignLog.add after close")
        k = rr.escape_entity_path_part(run_name(record.metadata.get("run_index", len(self.runs)),
                                                record.metadata.get("table", RUNS)))
        if k in self.runs:
            raise ValueError(f"run_index {k} is already in {self.path}")
        self.runs.append(k)
        rec, base = self._rec, f"runs/{k}"
        rec.log(f"{base}/metadata", rr.TextDocument(json.dumps(dict(record.metadata), indent=2)), static=True)
        if record.events:
            ns = sim_time_ns([e.t for e in record.events]).astype("timedelta64[ns]")
            rec.send_columns(f"{base}/events", indexes=_times(ns), columns=rr.TextLog.columns(
                text=[f"run {k} {e.kind} {json.dumps(e.detail)}" for e in record.events],
                level=["ERROR" if e.kind == "failure" else "INFO" for e in record.events]))
        if len(record) == 0:
            return
        rows = decimated_rows(len(record), self.every)
        s, ns = record.state[rows], sim_time_ns(record.t[rows]).astype("timedelta64[ns]")
        points = to_view(s[:, 0], s[:, 1], s[:, 2])
        strips, colors = _strips(points, record.intervening[rows])
        rec.log(f"{base}/trajectory", rr.LineStrips3D(strips, colors=colors, labels=[f"run {k}"] * len(strips)), static=True)
        rec.send_columns(f"{base}/vehicle", indexes=_times(ns), columns=rr.Transform3D.columns(
            translation=points, quaternion=wind_axes_quaternion(s[:, 5], s[:, 4], record.bank[rows])))
        rec.send_columns(f"{base}/vehicle/body", indexes=_times(ns), columns=rr.Transform3D.columns(
            quaternion=pitch_quaternion(record.alpha[rows])))
        rec.log(f"{base}/vehicle/body", rr.Boxes3D(half_sizes=[VEHICLE_HALF_SIZE_FT], colors=[NOMINAL_RGB]), static=True)
        rec.log(f"{base}/vehicle/velocity", rr.Arrows3D(vectors=[(ARROW_FT, 0.0, 0.0)], colors=[NOMINAL_RGB]), static=True)
        for name, (_title, values) in SERIES.items():
            v = values(record)[rows]
            keep = np.isfinite(v)  # margin is NaN without an envelope: no point there
            if keep.any():
                rec.log(f"{base}/{name}", rr.SeriesLines(names=[f"run {k} {name}"]), static=True)
                rec.send_columns(f"{base}/{name}", indexes=_times(ns[keep]), columns=rr.Scalars.columns(scalars=v[keep]))

    def close(self, error=None, layout_runs=None):
        """Write the default layout and finalize: under `path` if error is None, else
        (an exception or its text, logged at campaign/interrupted) under
        `interrupted_path`. layout_runs: the runs the layout's plots list (default this
        file's; a campaign's files list all its runs so far). A second call does nothing."""
        if self._closed:
            return
        self._closed = True
        try:
            if error is not None:
                self._rec.log("campaign/interrupted", rr.TextDocument(_describe(error)), static=True)
            runs = self.runs if layout_runs is None else layout_runs
            self._rec.send_blueprint(_blueprint(runs), make_active=True, make_default=True)
            self._rec.flush()
        finally:
            self._rec.disconnect()
        os.replace(self.part_path, self.path if error is None else self.interrupted_path)


def write_rerun(path, records, runway_box_ft=100.0, envelope_slice=None, every=1):
    """Write one .rrd holding every run of `records` (an iterable of FlightRecord or
    FlightData), each under runs/{run_index}/; see RerunCampaignLog for the arguments."""
    with RerunCampaignLog(path, runway_box_ft, envelope_slice, every) as log:
        for record in records:
            log.add(record)


def view(path):
    """Open the rerun viewer (the one bundled with this interpreter's rerun-sdk) on an .rrd
    file, or on every .rrd of a folder (a campaign's files, one recording); returns the
    viewer's process without waiting for it."""
    path = Path(path)
    if path.is_dir():
        files = sorted(path.glob("*.rrd"))
        if not files:
            raise InputError(f"{path}: the folder holds no rerun recording (*.rrd)")
    elif path.is_file():
        files = [path]
    else:
        raise InputError(f"{path}: no such recording")
    return subprocess.Popen([sys.executable, "-m", "rerun_cli", *map(str, files)])


def _describe(error):
    """An error's text: a string as it is, an exception as 'Type: message'."""
    if isinstance(error, str):
        return error
    return f"{type(error).__name__}: {error}" if str(error) else type(error).__name__


def _times(ns):
    """The sim_time index column for times in timedelta64[ns]."""
    return [rr.TimeColumn(TIMELINE, duration=ns)]


def _strips(points, intervening):
    """Split a path at every change of `intervening`; each piece shares its first point
    with the previous one, so the line is continuous. Returns (strips, colors)."""
    cuts = np.flatnonzero(np.diff(intervening.astype(np.int8))) + 1
    starts, ends = np.r_[0, cuts], np.r_[cuts, len(points)]
    strips = [points[max(a - 1, 0):b] for a, b in zip(starts, ends)]
    colors = [INTERVENING_RGB if intervening[a] else NOMINAL_RGB for a in starts]
    return strips, colors


def _blueprint(runs):
    """A 3D view of everything beside one time-series plot per quantity over all runs,
    and the event log."""
    plots = {}
    for name, (title, _values) in SERIES.items():
        plots.setdefault(title, []).extend(f"/runs/{k}/{name}" for k in runs)
    series = [rrb.TimeSeriesView(name=title, origin="/", contents=paths) for title, paths in plots.items()]
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Vertical(rrb.Spatial3DView(name="runway frame (Y left)", origin="/", contents=["/world/**", "/runs/**"]),
                     rrb.TextLogView(name="events", origin="/", contents=["/runs/**"]), row_shares=[3, 1]),
        rrb.Grid(*series), column_shares=[3, 2]))
