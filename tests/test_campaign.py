"""Campaigns fly real JSBSim runs through fly_run: serial, two worker processes and a Dask
LocalCluster give the same rows; an interrupted campaign (stopped part way, or Ctrl-C)
resumes to exactly one row per run, identical to an uninterrupted one, and SIGTERM stops
a campaign as Ctrl-C does, leaving valid logs and no process behind; a worker killed
(SIGKILL) in a run costs that run one attempt, and a run whose workers die twice is an
error row while the campaign goes on; bad scenarios and folders are refused before
anything is written.

The scenario is small on purpose: a coarse envelope over a low domain and short
straight-in approaches from the box, controller off (this tests the machinery, not the
envelope's verdicts)."""

import contextlib
import hashlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
import types
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import pytest

from testbed import campaign, envelope, scenario
from testbed.campaign import TEST_KILL_ENV, WORKER_LOST, run_campaign
from testbed.cli import main
from testbed.errors import InputError
from testbed.flyrun import RUN_COLUMNS
from testbed.store import COLUMNS, FILENAME, TIMING_COLUMNS, Store

RUNS = 40
SCENARIO = f"""name = "machinery"
[flight_domain]
max_altitude_ft = 2000.0
min_x_ft = -8000.0
max_x_ft = 3000.0
max_abs_y_ft = 3000.0
[envelope]
slow_speed_axis = false
fast_grid = [11, 11, 11]
slow_grid = [9, 11, 9, 9]
scheme = "first_order"
[initial]
distribution = "box"
min_altitude_ft = 600.0
max_altitude_ft = 900.0
min_x_ft = -4000.0
max_x_ft = -3000.0
min_y_ft = -100.0
max_y_ft = 100.0
min_speed_kt = 190.0
max_speed_kt = 210.0
min_gamma_deg = -12.0
max_gamma_deg = -8.0
min_heading_deg = -3.0
max_heading_deg = 3.0
[guidance]
nominal = "approach"
[controller]
enabled = false
[campaign]
runs = {RUNS}
seed = 5
[logging]
mcap = true
rerun = true
every_steps = 3
"""
QUIET = dict(progress=lambda _line: None)


def _flight_rows(out_dir):
    """The rows without the wall-time columns, in run-index order."""
    with Store.open(out_dir / FILENAME) as store:
        return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in store.rows()]


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """The scenario file, its envelope cache, and the rows of a serial campaign."""
    root = tmp_path_factory.mktemp("campaign")
    path = root / "machinery.toml"
    path.write_text(SCENARIO)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GLIDEBACK_CACHE", str(root / "cache"))
        result = run_campaign(path, root / "serial", workers=1, **QUIET)
        yield path, root, _flight_rows(root / "serial"), result


@pytest.fixture
def cache(setup, monkeypatch):
    monkeypatch.setenv("GLIDEBACK_CACHE", str(setup[1] / "cache"))


def test_serial_campaign_stores_every_run_once_and_reports(setup):
    _path, root, rows, result = setup
    assert tuple(COLUMNS) == RUN_COLUMNS
    assert (result.stored, result.total, result.flown, result.interrupted) == (RUNS, RUNS, RUNS, False)
    assert [r["run_index"] for r in rows] == list(range(RUNS))
    assert all(r["seed"] == 5 and r["outcome"] in ("landed", "touchdown_violation", "failure") for r in rows)
    assert len({(r["h0_ft"], r["x0_ft"]) for r in rows}) == RUNS  # every run its own draw
    out = root / "serial"
    assert sorted(p.name for p in (out / "runs").iterdir()) == sorted(f"run-{k}.mcap" for k in range(RUNS))
    assert (out / "campaign.rrd").stat().st_size > 0 and (out / "envelope.npz").is_file()
    assert (out / "results.csv").read_text().count("\n") == RUNS + 1
    summary = (out / "summary.json").read_text()
    assert f'"runs": {RUNS}' in summary and (out / "plots" / "trajectories.png").is_file()
    with Store.open(out / FILENAME) as store:
        assert store.campaign()["scenario_text"] == SCENARIO


def test_the_report_rebuilt_from_the_folder_draws_what_the_campaign_drew(setup):
    """The campaign hands its loaded envelope to the report instead of loading envelope.npz
    again; `glideback report` loads the file: the same plots, byte for byte."""
    from testbed.report import PLOTS, write_report
    out = setup[1] / "serial"
    drawn = {name: (out / "plots" / f"{name}.png").read_bytes() for name in PLOTS}
    write_report(out, **QUIET)
    assert {name: (out / "plots" / f"{name}.png").read_bytes() for name in PLOTS} == drawn


def _recorded_runs(path):
    """The run indices in a rerun recording file (entities runs/K/...)."""
    from rerun.chunk import RrdReader
    return {int(chunk.entity_path.split("/")[2]) for chunk in RrdReader(path).stream()
            if chunk.entity_path.startswith("/runs/")}


def test_two_processes_and_dask_give_the_serial_rows(setup, cache, monkeypatch):
    path, root, rows, _ = setup
    monkeypatch.setattr(campaign, "RERUN_RUNS_PER_FILE", 15)  # the recording in files of 15 runs
    run_campaign(path, root / "pool", workers=2, report=False, **QUIET)
    assert _flight_rows(root / "pool") == rows
    files = sorted((root / "pool").glob("*.rrd"))
    assert [f.name for f in files] == ["campaign-2.rrd", "campaign-3.rrd", "campaign.rrd"]
    recorded = [_recorded_runs(f) for f in files]
    assert sorted(map(len, recorded)) == [10, 15, 15] and set().union(*recorded) == set(range(RUNS))
    from rerun.chunk import RrdReader  # one campaign, one rerun recording across its files (stop 33)
    assert len({entry.recording_id for f in files for entry in RrdReader(f).recordings()}) == 1
    from distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        run_campaign(path, root / "dask", scheduler=cluster.scheduler_address, report=False, **QUIET)
    assert _flight_rows(root / "dask") == rows
    assert len(list((root / "dask" / "runs").glob("run-*.mcap"))) == RUNS
    # each worker process wrote the envelope it was sent to the temporary folder, loaded it
    # and removed it: nothing is left behind on the worker's host
    sha16 = hashlib.sha256((root / "dask" / "envelope.npz").read_bytes()).hexdigest()[:16]
    assert not list(Path(tempfile.gettempdir()).glob(f"glideback-envelope-{sha16}*"))


def test_guarded_runs_give_the_same_rows_in_any_process_and_order(setup, cache, tmp_path):
    """The runs of one process share the controller's policy, scratch buffers and
    evaluation cache (flyrun._controller): with the careless pilot, the controller on and
    the worst-case wind re-chosen every step, a run's row must not depend on which runs its
    process flew before it. Serial against two workers, and the runs flown in reverse order
    in one process."""
    path = tmp_path / "guarded.toml"
    path.write_text(SCENARIO.replace('nominal = "approach"', 'nominal = "pilot"')
                    .replace("enabled = false", "enabled = true").replace(f"runs = {RUNS}", "runs = 6")
                    + '[wind_sampling]\nmode = "worst-case"\n')
    run_campaign(path, tmp_path / "serial", workers=1, report=False, **QUIET)
    rows = _flight_rows(tmp_path / "serial")
    assert any(r["interventions"] > 0 for r in rows)  # the controller flew
    run_campaign(path, tmp_path / "pool", workers=2, report=False, **QUIET)
    assert _flight_rows(tmp_path / "pool") == rows
    from testbed.flyrun import fly_run
    scn = scenario.load(path)
    env = envelope.load(tmp_path / "serial" / "envelope.npz")
    backwards = {k: fly_run(scn, k, tmp_path / "reverse", env, log_mcap=False) for k in reversed(range(6))}
    assert [{c: v for c, v in backwards[k].items() if c not in TIMING_COLUMNS} for k in range(6)] == rows


def test_pool_workers_are_forked_with_their_modules_and_one_numba_thread(monkeypatch):
    """The local workers come from a forkserver that imported the flight's modules once
    (campaign.WORKER_PRELOAD), with one numba thread set before numba was imported there.
    The probes are stdlib calls, so that unpickling them imports nothing of the project."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import forkserver
    monkeypatch.chdir(Path(campaign.__file__).resolve().parent.parent)
    context = campaign.pool_context()
    assert context.get_start_method() == "forkserver"
    with ProcessPoolExecutor(1, mp_context=context) as pool:
        assert pool.submit(os.getppid).result() == forkserver._forkserver._forkserver_pid
        assert pool.submit(eval, "'testbed.flyrun' in __import__('sys').modules").result()
        assert pool.submit(eval, "__import__('numba').config.NUMBA_NUM_THREADS").result() == 1


def test_the_forkserver_outlives_sigint_and_sigterm(monkeypatch):
    """The forkserver ignores SIGINT and SIGTERM (a signal to the campaign's process group
    must not end it while its workers finalise their logs); this process's handlers are
    as they were."""
    from multiprocessing import forkserver
    monkeypatch.chdir(Path(campaign.__file__).resolve().parent.parent)
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    campaign.pool_context()
    assert {sig: signal.getsignal(sig) for sig in before} == before
    pid = forkserver._forkserver._forkserver_pid
    ignored = int(Path(f"/proc/{pid}/status").read_text().split("SigIgn:")[1].split()[0], 16)
    assert ignored >> (signal.SIGINT - 1) & 1 and ignored >> (signal.SIGTERM - 1) & 1


def test_a_worker_with_another_copy_of_the_code_refuses_to_start(setup, tmp_path):
    """A worker whose testbed or reach is not the campaign's stops at its initializer,
    instead of flying other code than the campaign records."""
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool
    path, root, _, _ = setup
    other = ("/elsewhere/testbed/__init__.py", campaign._code_origins()[1])
    initargs = (scenario.load(path), root / "serial" / "envelope.npz", tmp_path, None, None, other, str(tmp_path))
    with ProcessPoolExecutor(1, mp_context=get_context("spawn"), initializer=campaign._init_worker,
                             initargs=initargs) as pool:
        with pytest.raises(BrokenProcessPool):
            pool.submit(os.getpid).result()


def _numba_process_lock():
    """In a pool worker: numba's threading layer started, the kind of lock it took."""
    import numba
    from numba.np.ufunc import parallel
    numba.get_num_threads()
    return type(parallel._backend_init_process_lock).__name__


def test_a_forked_worker_leaves_no_semaphore_to_the_resource_tracker(setup, tmp_path, monkeypatch):
    """numba takes a multiprocessing lock (a named semaphore) in a process whose start
    method forks; a worker stopped by SIGTERM would leave it to the resource tracker, which
    warns of a leak at the campaign's exit (seen on Ctrl-C). The worker's method is spawn,
    so numba takes none."""
    from concurrent.futures import ProcessPoolExecutor
    monkeypatch.chdir(Path(campaign.__file__).resolve().parent.parent)
    path, root, _, _ = setup
    (tmp_path / "runs").mkdir()
    initargs = (scenario.load(path), root / "serial" / "envelope.npz", tmp_path, None, None, campaign._code_origins(),
                str(tmp_path))
    with ProcessPoolExecutor(1, mp_context=campaign.pool_context(), initializer=campaign._init_worker,
                             initargs=initargs) as pool:
        assert pool.submit(_numba_process_lock).result() == "_nop"


def test_no_forkserver_where_it_would_import_another_copy_of_the_code(tmp_path, monkeypatch):
    """Python's forkserver imports from the working folder first: a folder holding another
    testbed or reach (a package or a module) gets spawned workers, which import what this
    process runs."""
    monkeypatch.chdir(tmp_path)
    assert campaign._forkserver_imports_this_code()
    for package in ("testbed", "reach"):
        (tmp_path / package).mkdir()
        assert not campaign._forkserver_imports_this_code()
        assert campaign.pool_context().get_start_method() == "spawn"
        (tmp_path / package).rmdir()
        (tmp_path / f"{package}.py").write_text("")  # a module of that name, too
        assert not campaign._forkserver_imports_this_code()
        (tmp_path / f"{package}.py").unlink()
    monkeypatch.chdir(Path(campaign.__file__).resolve().parent.parent)
    assert campaign._forkserver_imports_this_code()


def test_a_dask_worker_with_several_threads_flies_one_run_at_a_time(setup, cache, monkeypatch):
    """A Dask worker started with several threads (dask-jobqueue's default) would fly runs
    at once on them, and a process's runs share the controller's scratch buffers and
    evaluation cache: the worker flies one at a time (campaign._DASK_RUN_LOCK), the
    campaign says so, and the rows are the serial ones. The worker runs in this process
    (processes=False), so that the runs in flight at once can be counted."""
    from distributed import LocalCluster
    path, root, rows, _ = setup
    flying, most, guard = [0], [0], threading.Lock()
    fly = campaign._dask_fly_locked

    def counted(*args):
        with guard:
            flying[0] += 1
            most[0] = max(most[0], flying[0])
        try:
            return fly(*args)
        finally:
            with guard:
                flying[0] -= 1
    monkeypatch.setattr(campaign, "_dask_fly_locked", counted)
    lines = []
    with LocalCluster(n_workers=1, threads_per_worker=3, processes=False, dashboard_address=None) as cluster:
        run_campaign(path, root / "dask-threads", scheduler=cluster.scheduler_address, report=False,
                     progress=lines.append)
    assert most[0] == 1
    assert any(line.startswith("note: Dask workers with more than one thread (3)") for line in lines), lines
    assert _flight_rows(root / "dask-threads") == rows


def test_stopped_part_way_then_resumed(setup, cache):
    path, root, rows, _ = setup
    out = root / "resumed"
    first = run_campaign(path, out, workers=1, max_runs=7, report=False, **QUIET)
    assert first.interrupted and first.stored == 7
    assert _flight_rows(out) == rows[:7]
    with pytest.raises(InputError, match="add --resume"):
        run_campaign(path, out, workers=1, **QUIET)
    second = run_campaign(path, out, workers=2, resume=True, report=False, **QUIET)
    assert (second.flown, second.stored, second.interrupted) == (RUNS - 7, RUNS, False)
    assert _flight_rows(out) == rows
    again = run_campaign(path, out, resume=True, report=False, **QUIET)  # nothing missing: nothing flown
    assert again.flown == 0 and _flight_rows(out) == rows


COMPARED_RUNS = 6


def _table_rows(out_dir, table):
    with Store.open(out_dir / FILENAME) as store:
        return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in store.rows(table)]


@pytest.fixture(scope="module")
def compared(setup):
    """The machinery scenario with the controller on and [controller] compare_without, 6
    runs: its file, and its serial campaign's folder, rows of both tables and progress."""
    from testbed.store import RUNS as TABLE
    from testbed.store import WITHOUT_CONTROLLER
    root = setup[1]
    path = root / "compared.toml"
    path.write_text(SCENARIO.replace("enabled = false", "enabled = true\ncompare_without = true")
                    .replace(f"runs = {RUNS}", f"runs = {COMPARED_RUNS}"))
    lines = []
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GLIDEBACK_CACHE", str(root / "cache"))
        result = run_campaign(path, root / "compared-serial", workers=1, progress=lines.append)
    out = root / "compared-serial"
    return path, out, _table_rows(out, TABLE), _table_rows(out, WITHOUT_CONTROLLER), result, lines


def test_a_campaign_compared_without_the_controller_flies_every_run_twice(compared, cache):
    """[controller] compare_without: every run K is flown as written (controller on) and
    again with the controller off, from the same start in the same wind; the rows go to
    the store's two tables, the logs to runs/ and runs-without-controller/, the rerun
    recording holds both, and the report pairs them. Stopped part way (between the two
    flights of a run) and resumed on two workers, it holds exactly one row per run and
    table, identical to the serial campaign's."""
    from mcap.reader import make_reader
    from rerun.chunk import RrdReader

    from testbed.store import RUNS as TABLE
    from testbed.store import WITHOUT_CONTROLLER
    path, out, on, off, serial, lines = compared
    assert (serial.stored, serial.total, serial.interrupted) == (2 * COMPARED_RUNS, 2 * COMPARED_RUNS, False)
    assert [r["run_index"] for r in on] == [r["run_index"] for r in off] == list(range(COMPARED_RUNS))
    for a, b in zip(on, off):
        assert {c: a[c] for c in START_COLUMNS} == {c: b[c] for c in START_COLUMNS}
        assert (b["interventions"], b["intervention_s"]) == (0, 0.0)
    assert sum(r["interventions"] for r in on) > 0  # the controller flew in some of them: two different flights
    start = next(line for line in lines if line.startswith("campaign "))
    assert f"{2 * COMPARED_RUNS} flights ({COMPARED_RUNS} runs, each with the controller and without it)" in start
    bar = [line for line in lines if line.startswith("[")]
    assert len(bar) == 2 * COMPARED_RUNS and f"{sum(r['landed'] for r in off)} without the controller" in bar[-1]
    assert bar[-1].startswith(f"[{'#' * 20}] {2 * COMPARED_RUNS}/{2 * COMPARED_RUNS} flights, ")
    assert sum("without the controller (" in line for line in bar) == COMPARED_RUNS  # the off flights named so
    for folder in ("runs", "runs-without-controller"):
        assert sorted(p.name for p in (out / folder).iterdir()) == sorted(f"run-{k}.mcap" for k in range(COMPARED_RUNS))
    with open(out / "runs-without-controller" / "run-2.mcap", "rb") as f:
        reader = make_reader(f)
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}["glideback"]
        intervening = [json.loads(m.data)["intervening"] for _s, _c, m in reader.iter_messages(topics=["/command"])]
    assert meta["controller"] == "false" and meta["table"] == WITHOUT_CONTROLLER and meta["run_index"] == "2"
    assert intervening and not any(intervening)
    names = {chunk.entity_path.split("/")[2] for chunk in RrdReader(out / "campaign.rrd").stream()
             if chunk.entity_path.startswith("/runs/")}
    assert names == {f"{k}{tail}" for k in range(COMPARED_RUNS) for tail in ("", "-without-controller")}
    summary = json.loads((out / "summary.json").read_text())
    paired, without = summary["paired"]["all"], summary["without_controller"]
    landed_on, landed_off = [bool(r["landed"]) for r in on], [bool(r["landed"]) for r in off]
    assert summary["complete"] and summary["landed"] == sum(landed_on) and without["landed"] == sum(landed_off)
    assert without["runs"] == paired["pairs"] == COMPARED_RUNS and paired["error_pairs_left_out"] == 0
    assert paired["landed_only_with_controller"] == sum(a and not b for a, b in zip(landed_on, landed_off))
    assert paired["landed_only_without_controller"] == sum(b and not a for a, b in zip(landed_on, landed_off))
    assert paired["both_landed"] + paired["neither_landed"] == sum(a == b for a, b in zip(landed_on, landed_off))
    assert "## With and without the safety controller" in (out / "summary.md").read_text()
    assert (out / "results-without-controller.csv").read_text().count("\n") == COMPARED_RUNS + 1
    assert (out / "plots" / "with_and_without_controller.png").stat().st_size > 0

    resumed = out.parent / "compared-resumed"
    first = run_campaign(path, resumed, workers=1, max_runs=5, **QUIET)
    assert first.stored == 5 and len(_table_rows(resumed, TABLE)) == 3 and len(_table_rows(resumed, WITHOUT_CONTROLLER)) == 2
    from testbed.report import write_report
    partial = write_report(resumed, **QUIET)  # `glideback report` on the stopped campaign: incomplete
    assert not partial["complete"] and "(and 2 of 6 without the controller) (incomplete" in (
        resumed / "summary.md").read_text()
    with pytest.raises(InputError, match=r"already holds this campaign \(5 of 12 flights stored\)"):
        run_campaign(path, resumed, workers=1, **QUIET)
    second = run_campaign(path, resumed, workers=2, resume=True, report=False, **QUIET)
    assert (second.flown, second.stored, second.interrupted) == (2 * COMPARED_RUNS - 5, 2 * COMPARED_RUNS, False)
    # the resumed part's recording: the 7 flights flown then, under their names
    later = {chunk.entity_path.split("/")[2] for chunk in RrdReader(resumed / "campaign-2.rrd").stream()
             if chunk.entity_path.startswith("/runs/")}
    assert later == {"2-without-controller"} | {f"{k}{tail}" for k in range(3, COMPARED_RUNS)
                                                 for tail in ("", "-without-controller")}
    assert _table_rows(resumed, TABLE) == on and _table_rows(resumed, WITHOUT_CONTROLLER) == off
    assert sorted(p.name for p in (resumed / "runs-without-controller").iterdir()) == sorted(
        f"run-{k}.mcap" for k in range(COMPARED_RUNS))


def test_a_compared_campaign_on_dask_gives_the_serial_rows_of_both_tables(compared, cache):
    """The Dask path carries the flights without the controller too (a Task sent as a
    tuple): both tables equal the serial campaign's, the logs in both folders."""
    from distributed import LocalCluster

    from testbed.store import RUNS as TABLE
    from testbed.store import WITHOUT_CONTROLLER
    path, serial, on, off = compared[:4]
    out = serial.parent / "compared-dask"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        result = run_campaign(path, out, scheduler=cluster.scheduler_address, report=False, **QUIET)
    assert (result.stored, result.interrupted) == (2 * COMPARED_RUNS, False)
    assert _table_rows(out, TABLE) == on and _table_rows(out, WITHOUT_CONTROLLER) == off
    for folder in ("runs", "runs-without-controller"):
        assert len(list((out / folder).glob("run-*.mcap"))) == COMPARED_RUNS


@pytest.mark.parametrize("mode", ["without", "without:always"])
def test_a_worker_killed_flying_without_the_controller_costs_that_flight_one_attempt(compared, cache, monkeypatch,
                                                                                      mode):
    """SIGKILL to the worker flying run 2 without the controller: that flight (not run 2
    with it) is blamed and flown again; killed once, it is stored in its table as the
    serial campaign flew it; killed on both attempts, it is that table's error row (the
    hint in its traceback flies it alone without the controller), the rest unchanged."""
    from testbed.store import RUNS as TABLE
    from testbed.store import WITHOUT_CONTROLLER
    path, serial, on, off = compared[:4]
    out = serial.parent / f"compared-killed-{mode.replace(':', '-')}"
    monkeypatch.setenv(TEST_KILL_ENV, f"2:{mode}")
    lines = []
    result = run_campaign(path, out, workers=2, report=False, progress=lines.append)
    assert (result.stored, result.interrupted) == (2 * COMPARED_RUNS, False)
    kills = (out / ".test-kills-2-without-controller").read_text().split()
    assert len(set(kills)) == (2 if mode.endswith("always") else 1) and not _kills(out, 2)
    died = [line for line in lines if "worker process died" in line]
    assert died and died[0].startswith("a worker process died (run 2 without the controller: pid "), died
    assert _table_rows(out, TABLE) == on
    got = _table_rows(out, WITHOUT_CONTROLLER)
    if not mode.endswith("always"):
        assert got == off
        return
    assert got[:2] + got[3:] == off[:2] + off[3:]
    lost = got[2]
    assert (lost["outcome"], lost["reason"], lost["landed"], lost["interventions"]) == ("error", WORKER_LOST, 0, 0)
    assert {c: lost[c] for c in START_COLUMNS} == {c: off[2][c] for c in START_COLUMNS}
    assert "run 2 without the controller was never finished" in lost["traceback"]
    assert "glideback fly SCENARIO --run 2 --without-controller" in lost["traceback"]


def _start_interrupting(path, out, workers, group=False):
    """A real `glideback campaign` subprocess, once it has stored 2 rows (its own session
    when `group`, so that a signal can go to all its processes)."""
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "testbed.cli", "campaign", str(path), "--out", str(out),
                             "--workers", str(workers)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, start_new_session=group)
    stored, deadline = 0, time.monotonic() + 120
    while stored < 2 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
        try:
            with contextlib.closing(sqlite3.connect(f"file:{out / FILENAME}?mode=ro", uri=True)) as db:
                stored = db.execute("SELECT count(*) FROM runs").fetchone()[0]
        except sqlite3.OperationalError:  # not created yet (read-only: the poll must not create it)
            pass
    assert proc.poll() is None, proc.communicate()[1]
    return proc


def _check_interrupted(out, rows, proc, status, name):
    """The stopped campaign's exit status and message, its finished rows (whole and right)
    and its recording; -> the rows kept."""
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == status, err
    assert f"interrupted by {name}" in err and "--resume" in err and "Traceback" not in err, err
    assert "leaked" not in err, err  # e.g. a worker's semaphore left to the resource tracker
    kept = _flight_rows(out)
    assert 2 <= len(kept) < RUNS
    assert kept == [rows[r["run_index"]] for r in kept]
    assert (out / "campaign.interrupted.rrd").is_file() and not (out / "campaign.rrd.part").exists()
    return kept


def _resume_gives_the_serial_rows(path, out, rows, kept):
    result = run_campaign(path, out, workers=1, resume=True, report=False, **QUIET)
    assert result.flown == RUNS - len(kept)
    assert _flight_rows(out) == rows
    assert (out / "campaign-2.rrd").is_file()


def test_ctrl_c_keeps_finished_runs_and_resume_flies_the_rest(setup, cache):
    path, root, rows, _ = setup
    out = root / "ctrl-c"
    proc = _start_interrupting(path, out, workers=2)
    proc.send_signal(signal.SIGINT)
    kept = _check_interrupted(out, rows, proc, 130, "SIGINT")
    _resume_gives_the_serial_rows(path, out, rows, kept)


def _descendants(pid):
    """The pids of the living processes descending from `pid` (from /proc)."""
    children = {}
    for entry in Path("/proc").iterdir():
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split() if entry.name.isdigit() else None
        except OSError:  # gone meanwhile
            continue
        if fields and fields[0] != "Z":
            children.setdefault(int(fields[1]), []).append(int(entry.name))
    found, todo = [], [pid]
    while todo:
        kids = children.get(todo.pop(), [])
        found += kids
        todo += kids
    return found


def _alive(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _readable(path):
    """The MCAP file's messages, read with the mcap package's reader, CRCs checked."""
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        return sum(1 for _ in reader.iter_messages()), {m.name for m in reader.iter_metadata()}


@pytest.mark.parametrize("workers, group", [(1, False), (2, False), (2, True)],
                         ids=["in-process", "pool", "pool-process-group"])
def test_sigterm_stops_like_ctrl_c_and_leaves_no_process(setup, cache, workers, group, tmp_path):
    """SIGTERM to the campaign (or to its whole process group, as a service manager sends
    it): exit 143, finished rows kept, every log of an unfinished run closed valid (or
    recoverable), no process left behind, and --resume completes it."""
    from testbed.mcaplog import INTERRUPTED_METADATA_NAME
    from testbed.recover import recover
    path, root, rows, _ = setup
    out = root / f"sigterm-{workers}-{group}"
    proc = _start_interrupting(path, out, workers, group)
    family = _descendants(proc.pid)
    assert len(family) >= (workers if workers > 1 else 0)  # the pool's workers (and its resource tracker)
    if group:
        os.killpg(proc.pid, signal.SIGTERM)
    else:
        proc.send_signal(signal.SIGTERM)
    kept = _check_interrupted(out, rows, proc, 143, "SIGTERM")
    deadline = time.monotonic() + 10
    while any(map(_alive, family)) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [pid for pid in family if _alive(pid)], "processes of the stopped campaign survive"
    stored = {r["run_index"] for r in kept}
    logs = {p.name: p for p in (out / "runs").iterdir()}
    assert {f"run-{k}.mcap" for k in stored} <= set(logs)
    # Runs not stored: a log finished just before the stop (its row not stored yet), or
    # one finalised as interrupted (rows up to the stop, maybe none yet), or one cut while
    # it was being finalised (recoverable).
    unfinished = {n: p for n, p in logs.items() if n not in {f"run-{k}.mcap" for k in stored}}
    for name, log in unfinished.items():
        if name.endswith(".mcap.part"):
            _readable(recover(log, tmp_path / f"{name}.recovered.mcap").out)
        else:
            _messages, metadata = _readable(log)
            assert name.endswith(".mcap") and name.endswith(".interrupted.mcap") == (
                INTERRUPTED_METADATA_NAME in metadata), name
    for k in stored:
        assert _readable(logs[f"run-{k}.mcap"])[0] > 0
    _resume_gives_the_serial_rows(path, out, rows, kept)
    assert not list((out / "runs").glob("*.interrupted.mcap")) and not list((out / "runs").glob("*.part"))


def test_the_campaign_links_its_envelope_and_workers_trust_only_that_file(setup, tmp_path):
    """OUT/envelope.npz is a hard link to the cache file the campaign loaded (no copy; the
    workers that map it share its pages), and a worker skips the content hash only while
    the file is the one the parent verified: a file changed since (here corrupted in a
    copy put in its place) is checked and refused."""
    from testbed.errors import InputError
    env_path = next((setup[1] / "serial").glob("envelope.npz"))
    cached = [p for p in (setup[1] / "cache").glob("envelope-*.npz") if os.path.samefile(p, env_path)]
    assert len(cached) == 1 and env_path.stat().st_nlink >= 2, (cached, env_path.stat().st_nlink)
    verified = campaign._identity(env_path)
    env = campaign._worker_envelope(env_path, verified)
    reference = envelope.load(env_path)
    assert np.array_equal(env.slow.values, reference.slow.values) and env.meta == reference.meta
    changed = tmp_path / "envelope.npz"
    raw = bytearray(env_path.read_bytes())
    at = raw.index(b"slow__values.npy") + 4096  # inside the slow values' data
    raw[at] ^= 0xFF
    changed.write_bytes(bytes(raw))
    with pytest.raises(InputError, match="content hash"):
        campaign._worker_envelope(changed, verified)


def _fly_in_a_worker(scn, env_path, out, tracks, k):
    """What a pool worker does with run k (a spawned process's target)."""
    campaign._init_worker(scn, env_path, out, None, None, campaign._code_origins(), tracks)
    campaign._worker_fly(campaign.Task(k))


def test_a_worker_stopped_by_sigterm_in_a_run_finalises_its_log(setup, cache, tmp_path):
    """SIGTERM to a pool worker in the middle of a run (slow: guidance at 1000 Hz): the run's
    log is closed valid as run-K.interrupted.mcap, and the worker dies of SIGTERM."""

    from testbed.mcaplog import INTERRUPTED_METADATA_NAME
    path = tmp_path / "slow.toml"
    path.write_text(SCENARIO.replace('nominal = "approach"', 'nominal = "approach"\nrate_hz = 1000.0')
                    + "[sim]\nrate_hz = 2000.0\n")
    scn = scenario.load(path)
    (tmp_path / "runs").mkdir()
    env_path = next((setup[1] / "serial").glob("envelope.npz"))
    worker = get_context("spawn").Process(target=_fly_in_a_worker, args=(scn, env_path, tmp_path, tmp_path, 3))
    worker.start()
    part, deadline = tmp_path / "runs" / "run-3.mcap.part", time.monotonic() + 60
    while not part.exists() and worker.is_alive() and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.2)  # well inside the flight, which takes seconds
    worker.terminate()
    worker.join(30)
    assert worker.exitcode == -signal.SIGTERM
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["run-3.interrupted.mcap"]
    messages, metadata = _readable(tmp_path / "runs" / "run-3.interrupted.mcap")
    assert messages > 100 and INTERRUPTED_METADATA_NAME in metadata


def _send_in_a_worker(scn, env_path, out, tracks, pipe):
    """A pool worker blocked sending 1 MB into a pipe nobody reads (a spawned target), as
    one sending its result to a pool that has stopped reading."""
    campaign._init_worker(scn, env_path, out, None, None, campaign._code_origins(), tracks)
    pipe.send_bytes(b"x" * 2**20)


def test_a_worker_stopped_while_it_sends_leaves_after_the_grace(setup, tmp_path):
    """SIGTERM to a worker out of a run waits (it may be half-way through sending a result
    the pool reads), but not for ever: a send that nobody reads ends with the worker
    dying of SIGTERM STOP_GRACE_S later."""
    from multiprocessing import Pipe, get_context
    path, root, _, _ = setup
    reader, writer = Pipe(duplex=False)
    worker = get_context("spawn").Process(target=_send_in_a_worker, args=(
        scenario.load(path), root / "serial" / "envelope.npz", tmp_path, tmp_path, writer))
    worker.start()
    deadline = time.monotonic() + 60
    while not (tmp_path / str(worker.pid)).exists() and time.monotonic() < deadline:  # its track file: initialised
        time.sleep(0.01)
    time.sleep(0.5)  # blocked in the send by now
    t0 = time.monotonic()
    worker.terminate()
    worker.join(30)
    assert worker.exitcode == -signal.SIGTERM
    assert time.monotonic() - t0 >= campaign.STOP_GRACE_S  # it waited before it gave up the send
    reader.close()


START_COLUMNS = ("run_index", "seed", "grp", "h0_ft", "x0_ft", "y0_ft", "v0_fps", "gamma0_rad", "psi0_rad",
                 "margin0", "wind_mode")


def _kills(out_dir, k):
    """The pids of the workers the test hook killed flying run k."""
    marker = out_dir / f".test-kills-{k}"
    return marker.read_text().split() if marker.is_file() else []


def _deaf_to_sigterm(deaf):
    """A spawned process's target: stuck where SIGTERM does nothing (`deaf` set once so)."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    deaf.set()
    time.sleep(600)


def test_a_worker_that_does_not_leave_after_sigterm_is_killed():
    """The pool's shutdown joins its workers; one stuck where its SIGTERM handler never runs
    (found: a worker blocked on a lock of the pool's queue that a killed worker held) would
    hold the campaign for ever. _Pool._reap kills it REAP_AFTER_S after the SIGTERM, and
    the death is not blamed on a run."""
    from types import SimpleNamespace
    deaf = get_context("spawn").Event()
    proc = get_context("spawn").Process(target=_deaf_to_sigterm, args=(deaf,))
    proc.start()
    assert deaf.wait(60)  # a start-up slower than a fixed sleep let SIGTERM in before SIG_IGN
    proc.terminate()
    lines, began = [], time.monotonic()
    reaped = campaign._Pool._reap(SimpleNamespace(progress=lines.append), [proc])
    proc.join()
    assert reaped == {proc.pid} and proc.exitcode == -signal.SIGKILL
    assert campaign.REAP_AFTER_S <= time.monotonic() - began < campaign.REAP_AFTER_S + 5
    assert lines == [f"worker pid {proc.pid} had not left {campaign.REAP_AFTER_S:g} s after SIGTERM: killed"]
    assert campaign._dead_runs([proc], "/nonexistent", reaped) == {}


def test_a_worker_that_died_on_its_own_is_not_taken_for_a_stuck_one():
    """The pool's manager thread joins a dead worker while _reap waits for it, and the
    loser of two waitpid calls on one child reads no exit code. When _reap joined, about 1
    in 10 such deaths read as still alive (found in CI: a run's death went unblamed and it
    was flown a third time). Here the test collects the exit status first, as the pool's
    thread does when it wins."""
    from types import SimpleNamespace
    proc = get_context("spawn").Process(target=time.sleep, args=(0.1,))
    proc.start()
    os.waitpid(proc.pid, 0)  # the status is gone: a join now reads no exit code
    lines = []
    assert campaign._Pool._reap(SimpleNamespace(progress=lines.append), [proc]) == set()
    assert lines == []


def test_a_worker_killed_in_a_run_is_retried_in_a_new_pool(setup, cache, monkeypatch):
    path, root, rows, _ = setup
    out = root / "killed-once"
    monkeypatch.setenv(TEST_KILL_ENV, "5")  # SIGKILL the worker flying run 5, first attempt only
    lines = []
    result = run_campaign(path, out, workers=2, report=False, progress=lines.append)
    assert (result.stored, result.flown, result.interrupted) == (RUNS, RUNS, False)
    assert len(_kills(out, 5)) == 1
    assert [line for line in lines if "worker process died" in line][0].startswith(
        "a worker process died (run 5: pid ")
    assert "killed by SIGKILL" in "".join(lines)
    assert _flight_rows(out) == rows  # one row per run, run 5 as the serial campaign flew it
    logs = sorted(p.name for p in (out / "runs").iterdir())
    assert logs == sorted(f"run-{k}.mcap" for k in range(RUNS))  # the killed attempt's .part was replaced


def test_a_run_whose_worker_dies_twice_is_an_error_row(setup, cache, monkeypatch):
    path, root, rows, _ = setup
    out = root / "killed-always"
    monkeypatch.setenv(TEST_KILL_ENV, "5:always")
    result = run_campaign(path, out, workers=2, progress=lambda _line: None)
    assert (result.stored, result.interrupted) == (RUNS, False)
    assert len(set(_kills(out, 5))) == 2  # two attempts, two worker processes
    got = _flight_rows(out)
    assert [r["run_index"] for r in got] == list(range(RUNS))
    assert got[:5] + got[6:] == rows[:5] + rows[6:]
    lost = got[5]
    assert (lost["outcome"], lost["reason"], lost["landed"]) == ("error", WORKER_LOST, 0)
    assert {c: lost[c] for c in START_COLUMNS} == {c: rows[5][c] for c in START_COLUMNS}
    assert lost["td_x_ft"] is None and lost["sim_s"] is None and lost["ok_sink"] is None
    assert "attempt 1: pid" in lost["traceback"] and "attempt 2: pid" in lost["traceback"]
    assert lost["traceback"].count("killed by SIGKILL") == 2
    summary = (out / "summary.json").read_text()  # the report takes the error row
    assert f'"runs": {RUNS}' in summary and WORKER_LOST in (out / "summary.md").read_text()


def test_a_run_that_loses_its_dask_worker_twice_is_an_error_row(setup, cache, monkeypatch):
    import dask
    from distributed import LocalCluster
    path, root, rows, _ = setup
    out = root / "dask-killed"
    monkeypatch.setenv(TEST_KILL_ENV, "5:always")
    lines = []
    # A LocalCluster closes for good the nanny of a worker that is not back
    # lost-worker-timeout (15 s) after it was lost; this test's workers die over and over,
    # so a slow restart (a loaded clean-clone CI run) caught between deaths left the
    # cluster with none. A real cluster's workers are restarted by their own manager.
    with dask.config.set({"distributed.deploy.lost-worker-timeout": "1h"}), \
            LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        result = run_campaign(path, out, scheduler=cluster.scheduler_address, report=False, progress=lines.append)
    assert (result.stored, result.interrupted) == (RUNS, False), (result.stop_signal, result.cluster_lost, lines[-3:])
    tries = dask.config.get("distributed.scheduler.allowed-failures") + 1  # Dask's own, per submission
    assert len(set(_kills(out, 5))) == 2 * tries
    assert "run 5: its Dask worker was lost (KilledWorker); submitted again" in lines
    got = _flight_rows(out)
    assert got[:5] + got[6:] == rows[:5] + rows[6:]
    assert (got[5]["outcome"], got[5]["reason"]) == ("error", WORKER_LOST)
    assert {c: got[5][c] for c in START_COLUMNS} == {c: rows[5][c] for c in START_COLUMNS}
    assert got[5]["traceback"].count("KilledWorker") == 2


def test_a_dask_run_cancelled_on_the_cluster_is_flown_again(setup, cache):
    """A run's task cancelled on the cluster (as a scheduler reconnect cancels every task of
    the client; Dask's wait then raises) is submitted again, and the rows are the serial ones.
    The task cancelled is one a worker is flying: Dask cannot stop it, so it flies on beside
    its resubmission, each attempt writing its own log until complete (a clean-clone CI run
    caught the two attempts renaming one run-K.mcap.part)."""
    from distributed import Future, LocalCluster, default_client
    path, root, rows, _ = setup
    out, lines, cancelled = root / "dask-cancelled", [], []

    def progress(line):
        lines.append(line)
        if line.startswith("[") and " 3/" in line and not cancelled:
            client = default_client()
            flying = [k for keys in client.processing().values() for k in keys if str(k).startswith("_dask_fly")]
            key = flying[0] if flying else next(k for k, state in client.futures.items()
                                                if str(k).startswith("_dask_fly") and state.status == "pending")
            cancelled.append(key)
            client.cancel([Future(key, client)])

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        result = run_campaign(path, out, scheduler=cluster.scheduler_address, report=False, progress=progress)
    assert (result.stored, result.interrupted) == (RUNS, False), (result, lines)
    assert len(cancelled) == 1 and sum("its Dask task was cancelled" in line for line in lines) == 1, lines
    assert _flight_rows(out) == rows
    logs = {p.name for p in (out / "runs").iterdir()}
    assert {f"run-{k}.mcap" for k in range(RUNS)} <= logs  # a cancelled attempt still flying may leave its .part
    assert all(name.endswith(".part") for name in logs - {f"run-{k}.mcap" for k in range(RUNS)}), logs
    for k in range(RUNS):
        assert _readable(out / "runs" / f"run-{k}.mcap")[0] > 0


def test_a_dask_cluster_left_without_workers_stops_the_campaign(setup, cache, tmp_path):
    """The cluster's last worker leaves after 3 runs and none comes back: the campaign stops
    after [cluster] no_workers_timeout_s with those runs kept (exit status 75 on the command
    line), and --resume on a live cluster completes it with the serial rows."""
    from distributed import LocalCluster
    path, root, rows, _ = setup
    quick = tmp_path / "quick-timeout.toml"
    quick.write_text(path.read_text() + "[cluster]\nno_workers_timeout_s = 3.0\n")
    out = root / "dask-no-workers"
    lines = []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        def progress(line):
            lines.append(line)
            if line.startswith("[") and " 3/" in line:
                cluster.scale(0)
        began = time.monotonic()
        result = run_campaign(quick, out, scheduler=cluster.scheduler_address, report=False, progress=progress)
        waited = time.monotonic() - began
    assert result.interrupted and "no worker for 3 s" in result.cluster_lost, result
    assert 3 <= result.stored < RUNS and waited < 60
    assert any(line.startswith("stopped: ") and "--resume" in line for line in lines), lines
    kept = _flight_rows(out)
    assert kept == [rows[r["run_index"]] for r in kept]
    assert (out / "campaign.interrupted.rrd").is_file()
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        again = run_campaign(quick, out, scheduler=cluster.scheduler_address, resume=True, report=False, **QUIET)
    assert (again.stored, again.interrupted, again.cluster_lost) == (RUNS, False, "")
    assert _flight_rows(out) == rows


BAD = {
    "unknown key": ("[campaign]\nruns = 3\ncolour = 'red'\n", "[campaign] colour", "unknown key"),
    "wrong type": ("[campaign]\nruns = 'many'\n", "[campaign] runs", "expected an integer"),
    "negative run count": ("[campaign]\nruns = -4\n", "[campaign] runs", "expected a value in [1, "),
    "missing wind file": ("[wind]\nprofile = 'no-such-winds.csv'\n", "[wind] profile", "not found"),
    "grid too small": ("[envelope]\nfast_grid = [4, 11, 11]\n", "[envelope] fast_grid", "outside [8, 201]"),
    "unit-less key": ("[flight_domain]\nmax_altitude = 3000.0\n", "[flight_domain] max_altitude", "no unit"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_scenario_is_refused_before_anything_is_written(tmp_path, case, capsys):
    text, key, expected = BAD[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "out"
    with pytest.raises(InputError) as info:
        run_campaign(path, out, workers=1, **QUIET)
    message = str(info.value)
    assert str(path) in message and key in message and expected in message
    assert not out.exists()
    assert main(["campaign", str(path), "--out", str(out)]) == 2
    assert key in capsys.readouterr().err and not out.exists()


def test_run_setup_errors_leave_no_output_folder(setup, tmp_path, cache, capfd):
    path = tmp_path / "sixd.toml"
    path.write_text(SCENARIO.replace("enabled = false", "enabled = true\nsource = \"6d\""))
    with pytest.raises(InputError, match=r"\[controller\] source"):
        run_campaign(path, tmp_path / "out", workers=1, **QUIET)
    assert not (tmp_path / "out").exists()
    # a start box beyond the ceiling: refused before the envelope is computed or loaded
    path.write_text(SCENARIO.replace("max_altitude_ft = 900.0", "max_altitude_ft = 2500.0"))
    with pytest.raises(InputError, match=r"\[initial\] max_altitude_ft = 2500: expected at or below "
                                         r"\[flight_domain\] max_altitude_ft = 2000"):
        run_campaign(path, tmp_path / "out", workers=1, progress=pytest.fail)
    assert not (tmp_path / "out").exists()
    # Found only by trying to draw a start: the campaign stops and leaves no folder behind.
    path.write_text(SCENARIO.replace('distribution = "box"', 'distribution = "inside"\nmargin = 0.9\nmax_draws = 100'))
    for workers in (1, 2):
        capfd.readouterr()
        with pytest.raises(InputError, match=r"\[initial\] max_draws"):
            run_campaign(path, tmp_path / "out", workers=workers, **QUIET)
        assert not (tmp_path / "out").exists()
        assert "Traceback" not in capfd.readouterr().err


def test_a_worker_whose_run_raised_is_not_left_flying(tmp_path, monkeypatch):
    """A run that raises (no initial state can be drawn) leaves its worker idle, not
    marked as flying: else the pool's stop (SIGTERM) raises Terminated out of the worker's
    wait for its next run, a traceback on the campaign's stderr (seen with 2 workers on
    a scenario whose envelope is empty)."""
    def raising(*_args, **_kwargs):
        raise InputError("no initial state")

    monkeypatch.setattr(campaign, "_fly_one", raising)
    scn = types.SimpleNamespace(raw={"logging": {"rerun": False}})
    monkeypatch.setattr(campaign, "_WORKER", dict(scn=scn, env=None, env_path=None, out_dir=tmp_path,
                                                  track=tmp_path / "track", test_kill=None, flying=False, stop=0))
    with pytest.raises(InputError):
        campaign._worker_fly(campaign.Task(3))
    assert campaign._WORKER["flying"] is False


def test_folders_that_cannot_take_the_campaign(setup, tmp_path):
    path, root, _, _ = setup
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="holds no campaign"):
        run_campaign(path, tmp_path / "busy", resume=True, **QUIET)
    other = tmp_path / "other.toml"
    other.write_text(SCENARIO.replace("seed = 5", "seed = 6"))
    with pytest.raises(InputError, match="another scenario"):
        run_campaign(other, root / "serial", resume=True, **QUIET)
    assert sorted(Path(tmp_path / "busy").iterdir()) == [tmp_path / "busy" / "notes.txt"]


@pytest.mark.parametrize("name", ["quickstart", "quickstart-v-free", "paper", "careless-pilot", "careless-pilot-v-free", "gusty"])
def test_shipped_scenarios_load(name):
    s = scenario.load(Path(__file__).resolve().parent.parent / "scenarios" / f"{name}.toml")
    assert s.name == name and s.raw["campaign"]["runs"] >= 24


def test_the_careless_pilot_is_flown_with_and_without_the_controller():
    """careless-pilot.toml is the issue's paired comparison in one file: the careless pilot
    from starts inside the envelope, the controller on, and every run flown again with it
    off."""
    raw = scenario.load(Path(__file__).resolve().parent.parent / "scenarios" / "careless-pilot.toml").raw
    assert raw["guidance"]["nominal"] == "pilot" and raw["initial"]["distribution"] == "inside"
    assert raw["controller"]["enabled"] is True and raw["controller"]["compare_without"] is True


def test_a_worker_stopped_inside_a_ctypes_callback_prints_no_traceback(capsys):
    """campaign._worker_unraisable: the Terminated that SIGTERM raises while numba loads
    compiled code (inside a ctypes callback, where it cannot propagate) is not printed;
    any other unraisable exception still is (raised here from __del__, also unraisable)."""
    import sys

    from testbed import campaign

    class RaisesWhenCollected:
        def __init__(self, exc):
            self.exc = exc

        def __del__(self):
            raise self.exc

    hook = sys.unraisablehook
    sys.unraisablehook = campaign._worker_unraisable
    try:
        RaisesWhenCollected(campaign.Terminated("SIGTERM: the campaign's worker pool was stopped"))
        assert capsys.readouterr().err == ""
        RaisesWhenCollected(ValueError("something else"))
        assert "ValueError: something else" in capsys.readouterr().err
    finally:
        sys.unraisablehook = hook
