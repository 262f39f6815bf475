"""Monte-Carlo campaigns: fly every run of a scenario, on this machine or a Dask cluster,
into one results store (`glideback campaign SCENARIO.toml`).

Order of work, so that a bad input costs nothing: the scenario is validated and the
output folder checked before anything is written; the envelope is computed or loaded
once, here in the parent (cache `$GLIDEBACK_CACHE`, else ~/.cache/glideback), and linked
(a hard link; a copy across file systems) as `OUT/envelope.npz`; then every run index
missing from `OUT/results.sqlite` is flown: in this process (workers=1), in local worker
processes (forked from a forkserver that imported their modules while the parent loaded
the envelope, else spawned; one numba and OpenMP thread each, the scenario loaded once per worker
and the envelope mapped from OUT/envelope.npz, its pages shared), or on a Dask cluster
(the scenario object, its wind profile read and its digest taken at load, and the
envelope file's bytes are sent to the workers, which need only the installed package and
the vehicle folder at the same path). The parent commits
each row as its run completes, appends the run to the campaign's rerun recording, and
prints a progress line with the run's result. Each run's MCAP log is written by the
worker that flew it, under `OUT/runs/` (on a cluster: a folder the workers can write,
at the same path; each attempt writes its own `run-K.mcap.<tag>.part` until the log is
complete, since a task cancelled on the cluster may still be flying beside its
resubmission). Run K depends on (seed, K) alone, so the rows are the same whatever
flies them and in whatever order. With [controller] compare_without each run K is two
Tasks, flown side by side: as written, and again with the controller off, whose row goes
to the store's table runs_without_controller and whose log to runs-without-controller/.

A worker that dies in a run (SIGKILL, the out-of-memory killer, a crash in native code;
on Dask a lost worker) costs that run one attempt: the runs in flight are flown again (in
a fresh process pool, or resubmitted to the cluster), and a run whose workers died on
MAX_ATTEMPTS attempts is stored as an "error" row (reason WORKER_LOST, the deaths in its
traceback column) while the campaign goes on.
A Dask cluster left with no worker for [cluster] no_workers_timeout_s stops the campaign
as a signal does (runs kept, logs closed), with exit status 75, so that it does not wait
forever on a cluster that is gone.

Ctrl-C or SIGTERM (or a crash) loses no finished run: `glideback campaign` stops flying,
terminates its workers (each finalises the MCAP log of the run it was flying as
`run-K.interrupted.mcap`), closes the rerun recording as `campaign.interrupted.rrd` and
exits with 130 (SIGINT) or 143 (SIGTERM); a second signal of the same kind stops it at
once. Storing a finished run (its row and its rerun entry) is never cut in half by
either. `--resume` then flies only the missing indices into the same store, and refuses
a store made from another scenario or another envelope.

The rerun recording is written in files of 500 flights, `campaign.rrd`, `campaign-2.rrd`,
..., and a resumed campaign continues it in the next one (open them together: `rerun
OUT/*.rrd`).

On a Dask cluster whose scheduler address is `tls://...`, the client's credentials come
from the scenario's [cluster] tls_* keys, else from Dask's config
(`distributed.comm.tls.ca-file`, `.client.cert`, `.client.key`, or the environment
variables DASK_DISTRIBUTED__COMM__TLS__...), and are checked before connecting.
"""

import contextlib
import faulthandler
import hashlib
import importlib
import importlib.machinery
import importlib.util
import math
import multiprocessing
import os
import shutil
import signal
import ssl
import sys
import tempfile
import threading
import time
import traceback
import uuid
from concurrent.futures import FIRST_COMPLETED, CancelledError, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from datetime import datetime, timezone
from importlib.metadata import version
from multiprocessing import connection as mp_connection
from multiprocessing import get_context
from pathlib import Path
from typing import NamedTuple

from testbed import scenario as scenario_mod
from testbed.errors import InputError
from testbed.store import FILENAME, RUNS, TABLES, WITHOUT_CONTROLLER, Store, run_name, tables_of
from testbed.units import FPS_PER_KT

ENVELOPE_FILE = "envelope.npz"
RUNS_DIR = "runs"
IN_FLIGHT_PER_WORKER = 2  # runs queued per worker: enough to keep it busy, few to cancel
EXIT_CLUSTER_LOST = 75  # sysexits' EX_TEMPFAIL: try again later (with --resume)
CLUSTER_POLL_S = 2.0  # a Dask campaign looks at its cluster this often while no run finishes
RESULT_FETCH_S = 30.0  # a finished Dask run's result not fetched in this time was lost with its worker
RERUN_RUNS_PER_FILE = 500  # runs per file of the rerun recording (see _Recording)
STOP_GRACE_S = 2.0  # a worker told to stop between runs leaves within this (see _worker_sigterm)
REAP_AFTER_S = STOP_GRACE_S + 3.0  # a worker sent SIGTERM still there after this is killed (_Pool._reap)
MAX_ATTEMPTS = 2  # attempts of a run whose worker dies, before it is stored as an error row
WORKER_LOST = "worker died twice (killed by a signal or crashed)"
TEST_KILL_ENV = "GLIDEBACK_TEST_KILL_RUN"  # test hook only: see _test_kill_armed


class Task(NamedTuple):
    """One run to fly: run K of the scenario, for the store's table `table` (RUNS: the
    scenario as written; WITHOUT_CONTROLLER: run K again with the controller off)."""

    run_index: int
    table: str = RUNS

    def __str__(self):
        return f"run {self.run_index}" + (" without the controller" if self.table == WITHOUT_CONTROLLER else "")


def code_version():
    """The package version and a digest of the reach and testbed sources."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for path in sorted([*root.joinpath("reach").rglob("*.py"), *root.joinpath("testbed").glob("*.py")]):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(path.read_bytes())
    return f"{version('glideback')}+{h.hexdigest()[:12]}"


@dataclass(frozen=True)
class CampaignResult:
    """What a call flew: the folder, the runs stored in all (of `total`: [campaign] runs,
    twice with [controller] compare_without), the runs flown now, the landed runs stored
    of the scenario as written (table RUNS), whether it stopped before the end (a signal or max_runs),
    the signal that stopped it (signal.SIGINT or SIGTERM; 0 for none), and why a Dask
    cluster stopped it (ClusterLost's message; empty for none)."""

    out_dir: Path
    stored: int
    total: int
    flown: int
    landed: int
    interrupted: bool
    stop_signal: int = 0
    cluster_lost: str = ""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread (see _stop_signals): a campaign, or a worker's
    run, stops as it does on Ctrl-C."""


def run_campaign(scenario_path, out_dir=None, workers=None, scheduler=None, resume=False,
                 progress=None, max_runs=None, report=True):
    """Fly the campaign of `scenario_path` into `out_dir` (default runs/<scenario name>).

    workers: local processes (default os.cpu_count(); 1 flies in this process);
    scheduler: a Dask scheduler address (then `workers` is ignored); resume: continue the
    campaign already in out_dir; progress: a callable taking one line of text (default:
    print to stderr); max_runs: fly at most this many of the missing flights (with
    [controller] compare_without a run K is two: max_runs may stop between them), then stop;
    report: write summary.json, summary.md and the plots when every run is stored.
    Raises InputError (before writing anything) for a bad scenario or output folder."""
    progress = progress or _stderr
    scenario_path = Path(scenario_path)
    scn = scenario_mod.load(scenario_path)
    scenario_mod.check_initial_box(scn)  # before the envelope, which may take minutes
    text, sha = scn.text, scn.sha256  # the text load parsed, not a second read of a file that may change
    out_dir = Path(out_dir) if out_dir is not None else Path("runs") / scn.name
    previous = _check_out_dir(out_dir, scenario_path, sha, resume, len(tables_of(scn.raw)))
    if workers is not None and workers < 1:
        raise InputError(f"--workers {workers}: expected at least 1")
    security = dask_security(scheduler, scn) if scheduler is not None else None
    local_workers = workers or os.cpu_count() or 1  # without a scheduler
    if scheduler is None and local_workers > 1:
        pool_context()  # the workers' forkserver imports their modules while the envelope loads
    if scn.raw["logging"]["rerun"]:  # and so does the recording's (rerun: about 0.6 s), the hash sharing the GIL
        threading.Thread(target=importlib.import_module, args=("testbed.rerunlog",), daemon=True).start()

    from testbed import envelope as envelope_mod
    from testbed.flyrun import setup
    problem = envelope_mod.Problem.from_scenario(scn)
    env, env_cache_path, _loaded = envelope_mod.compute_or_load(problem, envelope_mod.cache_dir(), progress)
    # the file this process has just read and verified (or written): the local workers
    # map the campaign's link to it without hashing it again while it is the same file
    verified = _identity(env_cache_path)
    setup(scn, env, out_dir / ENVELOPE_FILE)  # what fly_run checks once per scenario, checked before any output
    if previous is not None and previous["envelope_key"] != env.meta.get("key"):
        raise InputError(f"{out_dir}: the campaign there was flown with envelope {previous['envelope_key'][:16]}, "
                         f"but the scenario now gives {str(env.meta.get('key'))[:16]} (the code, vehicle or winds "
                         "changed); start a new campaign in another folder")

    created = not out_dir.exists()
    store = None
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / RUNS_DIR).mkdir(exist_ok=True)
        env_path = out_dir / ENVELOPE_FILE
        if previous is None:
            _link_or_copy(env_cache_path, env_path)
            campaign = dict(name=scn.name, scenario_path=str(scn.source), scenario_text=text, scenario_sha256=sha,
                            seed=scn.raw["campaign"]["seed"], runs=scn.raw["campaign"]["runs"],
                            code_version=code_version(), envelope_key=env.meta.get("key", ""),
                            started_utc=datetime.now(timezone.utc).isoformat(timespec="seconds"))
            store = Store.create(out_dir / FILENAME, campaign)
        else:
            if not env_path.is_file():
                _link_or_copy(env_cache_path, env_path)
            store = Store.open(out_dir / FILENAME)
            if previous["code_version"] != code_version():
                progress(f"note: the campaign was started with code {previous['code_version']}, "
                         f"resumed with {code_version()}")
    except BaseException:
        if store is not None:
            store.close()
        if created:
            shutil.rmtree(out_dir, ignore_errors=True)
        raise

    with store:
        runs, tables = scn.raw["campaign"]["runs"], tables_of(scn.raw)
        total = runs * len(tables)
        done = {table: store.done(table) for table in tables}
        # run K's flights side by side, so that a campaign stopped part way holds pairs
        missing = [Task(k, table) for k in range(runs) for table in tables if k not in done[table]]
        todo = missing if max_runs is None else missing[:max_runs]
        stored_before = sum(map(len, done.values()))
        landed = {table: sum(1 for r in store.rows(table) if r["landed"]) for table in tables}
        unit = "flights" if len(tables) > 1 else "runs"  # with compare_without a run is two flights
        compared = f" ({runs} runs, each with the controller and without it)" if len(tables) > 1 else ""
        progress(f"campaign {scn.name!r}: {total} {unit}{compared}, {stored_before} stored, flying {len(todo)} "
                 f"into {out_dir}")
        bar = _Progress(total, stored_before, landed, progress, unit)
        local = scheduler is None and local_workers > 1 and len(todo) > 1
        pool, rerun_log, stop_signal, lost = None, None, 0, ""
        try:
            try:
                if local:  # the workers start up while this process opens the rerun recording
                    pool = _Pool(local_workers, scn, env, env_path, out_dir, todo, progress,
                                 verified)
                if scn.raw["logging"]["rerun"] and todo:
                    rerun_log = _Recording(out_dir, scn, env, store.campaign(),
                                           [run_name(k, table) for table in tables for k in sorted(done[table])])

                def finished(task, row, record):
                    with _atomic():  # a signal waits until the row and its rerun entry are both stored
                        store.add(row, task.table)
                        if rerun_log is not None and record is not None:
                            rerun_log.add(record)
                        bar.update(task, row)

                if scheduler is not None:
                    _fly_dask(scheduler, security, scn, env, env_path, out_dir, todo, finished, progress)
                elif pool is None:
                    _fly_serial(scn, env, env_path, out_dir, todo, finished)
                else:
                    pool.fly(finished)
            finally:
                if pool is not None:
                    pool.close()
        except KeyboardInterrupt as exc:
            stop_signal = signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT
            if rerun_log is not None:
                rerun_log.close(error=exc)
            progress(f"interrupted by {signal.Signals(stop_signal).name}: {bar.stored} of {total} {unit} stored in "
                     f"{store.path}; `glideback campaign {scenario_path} --out {out_dir} --resume` flies the rest")
        except ClusterLost as exc:
            lost = str(exc)
            if rerun_log is not None:
                rerun_log.close(error=exc)
            progress(f"stopped: {lost}: {bar.stored} of {total} {unit} stored in {store.path}; start workers, then "
                     f"`glideback campaign {scenario_path} --out {out_dir} --scheduler {scheduler} --resume` flies "
                     "the rest")
        except BaseException as exc:
            if rerun_log is not None:
                rerun_log.close(error=exc)
            if created and not any(store.done(table) for table in tables):  # e.g. no start can be drawn: leave nothing
                store.close()
                shutil.rmtree(out_dir, ignore_errors=True)
            raise
        if rerun_log is not None:
            rerun_log.close()
        stored = sum(len(store.done(table)) for table in tables)
    complete = stored == total
    if report and complete:
        from testbed.report import write_report
        write_report(out_dir, csv=True, progress=progress, envelope=env)  # env is envelope.npz's (same key)
    return CampaignResult(out_dir, stored, total, bar.flown, bar.landed[RUNS], bool(stop_signal) or not complete,
                          stop_signal, lost)


def _check_out_dir(out_dir, scenario_path, sha, resume, per_run):
    """The campaign row of the resumable store in out_dir, or None for a fresh start;
    InputError for a folder that cannot take this campaign (per_run: flights per run,
    2 with [controller] compare_without)."""
    if not out_dir.exists():
        return None
    if not out_dir.is_dir():
        raise InputError(f"{out_dir}: not a folder (expected an output folder for the campaign)")
    if not any(out_dir.iterdir()):
        return None
    if not (out_dir / FILENAME).is_file():
        raise InputError(f"{out_dir}: the folder is not empty and holds no campaign ({FILENAME}); "
                         "choose another --out")
    with Store.open(out_dir / FILENAME) as store:
        previous, stored = store.campaign(), sum(len(store.done(table)) for table in TABLES)
    if previous["scenario_sha256"] != sha:
        raise InputError(f"{out_dir}: holds a campaign of another scenario ({previous['scenario_path']}, "
                         f"sha256 {previous['scenario_sha256'][:12]}), not of {scenario_path} "
                         f"(sha256 {sha[:12]}); choose another --out")
    if not resume:
        raise InputError(f"{out_dir}: already holds this campaign ({stored} of {previous['runs'] * per_run} "
                         f"flights stored); "
                         "add --resume to fly the missing runs, `glideback report` to rebuild the report, "
                         "or choose another --out")
    return previous


class _Recording:
    """The campaign's rerun recording, in files of at most RERUN_RUNS_PER_FILE runs:
    campaign.rrd, then campaign-2.rrd, campaign-3.rrd, ... (a resumed campaign goes on
    with the next free number). rerun's SDK keeps memory for much of what one file was
    sent until it is closed (rerun-sdk 0.41; rerun issue 12623), so one file for a long
    campaign would make this process grow without bound. The files share one rerun
    recording id, derived from the campaign's store row (scenario digest and start time),
    and each file's layout lists every run stored so far (stored: the run indices already
    in the store, for a resumed campaign), so that `rerun campaign*.rrd` shows the
    campaign as one recording (the runs flown without the controller as
    runs/K-without-controller). Rows are decimated as the MCAP logs are ([logging]
    every_steps)."""

    def __init__(self, out_dir, scn, env, campaign_row, stored):
        """stored: the names (testbed.store.run_name) of the runs already stored."""
        from testbed.report import envelope_profile_strips
        self.out_dir, self.box_ft = out_dir, scn.raw["touchdown"]["half_length_ft"]
        self.strips = envelope_profile_strips(env, scn.raw["flight_domain"])
        self.every = scn.raw["logging"]["every_steps"]
        self.recording_id = str(uuid.uuid5(uuid.NAMESPACE_URL, "glideback-campaign:" + campaign_row["scenario_sha256"]
                                           + ":" + campaign_row["started_utc"]))
        self.all_runs = list(stored)
        self.log = self._open()

    def _open(self):
        from testbed.rerunlog import RerunCampaignLog
        path, n = self.out_dir / "campaign.rrd", 1
        while path.exists() or path.with_name(f"{path.stem}.interrupted.rrd").exists():
            n += 1
            path = self.out_dir / f"campaign-{n}.rrd"
        return RerunCampaignLog(path, runway_box_ft=self.box_ft, envelope_slice=self.strips, every=self.every,
                                recording_id=self.recording_id)

    def add(self, record):
        if len(self.log.runs) >= RERUN_RUNS_PER_FILE:
            self.log.close(layout_runs=self.all_runs)
            self.log = self._open()
        self.log.add(record)
        self.all_runs.append(self.log.runs[-1])

    def close(self, error=None):
        self.log.close(error=error, layout_runs=self.all_runs)


# Flying ----------------------------------------------------------------------------------------

def _link_or_copy(source, target):
    """target as a hard link to source (the envelope cache file: no copy of its hundreds of
    MB, and the workers that map it share its pages), else (another file system) a copy.
    Envelope files are replaced by a rename, never rewritten, so the link keeps the
    campaign's envelope whatever becomes of the cache."""
    try:
        os.link(source, target)
    except OSError:
        shutil.copyfile(source, target)


def _identity(path):
    """(device, inode, size, modification ns) of the file at path: the same file unchanged."""
    st = os.stat(path)
    return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns


def _worker_envelope(path, verified):
    """The envelope at path, mapped (envelope.load), its content hash checked unless the
    file is still the one the parent verified (`verified`: its _identity then, or None)."""
    from testbed import envelope as envelope_mod
    return envelope_mod.load(path, verify=_identity(path) != verified)


def _fly_one(scn, env, env_path, out_dir, task, rerun, part_tag=""):
    """One run (a Task) through testbed.flyrun: (row, its FlightData for the rerun
    recording or None)."""
    from testbed.flyrun import fly_run
    result = fly_run(scn, task.run_index, out_dir, env, envelope_path=env_path, log_rerun_record=rerun,
                     log_part_tag=part_tag, table=task.table)
    return result if rerun else (result, None)


def _fly_serial(scn, env, env_path, out_dir, todo, finished):
    rerun = scn.raw["logging"]["rerun"]
    for task in todo:
        finished(task, *_fly_one(scn, env, env_path, out_dir, task, rerun))


# what every local worker imports, once in the forkserver its processes are forked from
# (worker_start first: one numba and OpenMP thread, set before numba is imported)
WORKER_PRELOAD = ["testbed.worker_start", "testbed.flyrun", "scipy.linalg.cython_blas"]


def pool_context():
    """The local workers' start method: forked from a server process that has imported
    their modules once (forkserver, started at the first call and kept for this process's
    life, with this process's environment of that moment), so that no worker imports
    numba, JSBSim and the testbed again; spawned where there is no forkserver, or where
    it would import another copy of the code."""
    try:
        context = get_context("forkserver")
    except ValueError:
        return get_context("spawn")
    if not _forkserver_imports_this_code():
        return get_context("spawn")
    context.set_forkserver_preload(WORKER_PRELOAD)
    _start_forkserver()
    return context


def _start_forkserver():
    """Start the forkserver deaf to SIGINT and SIGTERM, which it keeps from its start: a
    Ctrl-C or a service manager's SIGTERM to the process group must not end it while the
    workers it forked finalise their logs (their exit codes come through it, and the pool
    would read 255 for workers still running). It leaves when this process does; each
    worker's initializer sets its own handlers. Outside the main thread (where handlers
    cannot be set) it starts as it is."""
    from multiprocessing import forkserver
    if threading.current_thread() is not threading.main_thread():
        forkserver.ensure_running()
        return
    previous = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        forkserver.ensure_running()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)


def _code_origins():
    """The files this process's testbed and reach packages come from."""
    return tuple(str(Path(importlib.util.find_spec(name).origin).resolve()) for name in ("testbed", "reach"))


def _forkserver_imports_this_code():
    """Python's forkserver imports its preloads with the working folder first on its path,
    not this process's path (Python 3.11): it is used only where any testbed or reach that
    the working folder holds (a package or a module) is the one running here. The workers
    check what they imported too (_init_worker)."""
    cwd = str(Path.cwd())
    for name, ours in zip(("testbed", "reach"), _code_origins()):
        spec = importlib.machinery.PathFinder.find_spec(name, [cwd])
        if spec is not None and (spec.origin is None or str(Path(spec.origin).resolve()) != ours):
            return False
    return True


_WORKER = {}


def _init_worker(scn, env_path, out_dir, verified, test_kill, code, tracks):
    """Process-pool initializer: one thread for numba and OpenMP (set before numba is first
    imported in this process), Ctrl-C left to the parent, SIGTERM finalising the run in
    flight (_worker_sigterm), the envelope loaded once (mapped; its content hash checked
    unless the file is still the one the parent verified, `verified` its _identity), and
    this worker's track file (the run it flies) cleared. A crash (SIGSEGV and the like)
    prints the worker's Python stack on the campaign's stderr (faulthandler): the pool
    reports only the signal. A worker whose testbed or reach is not the campaign's
    (`code`, its _code_origins) refuses to start."""
    faulthandler.enable()
    here = _code_origins()
    if here != tuple(code):
        raise RuntimeError(f"this worker imported {here}, the campaign runs {tuple(code)}: run the "
                           "campaign from another working folder, or with --workers 1")
    # numba's threading layer takes a multiprocessing lock in a process whose start method
    # forks (a forked worker's is its pool's), which a worker stopped by SIGTERM leaves to
    # the resource tracker, and it warns of a leak as the campaign exits: a worker starts
    # no process of its own, so its method is spawn
    multiprocessing.set_start_method("spawn", force=True)
    from testbed import worker_start
    worker_start.one_thread_each()  # a spawned worker's (a forked one has its server's)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _worker_sigterm)
    sys.unraisablehook = _worker_unraisable
    track = Path(tracks, str(os.getpid()))
    track.write_text("")  # a reused pid must not inherit a dead worker's run
    _WORKER.update(scn=scn, env=_worker_envelope(env_path, verified), env_path=env_path, out_dir=out_dir, track=track,
                   test_kill=test_kill, flying=False, stop=0, grace_over=False)


def _worker_sigterm(signum, _frame):
    """In a worker: SIGTERM in a run raises Terminated through it, so that its MCAP log is
    finalised as run-K.interrupted.mcap, and the worker then dies of it. Out of a run it
    marks the worker to die when it is next given one, or STOP_GRACE_S later: it may be
    sending a result, and a worker killed half-way through that leaves the pool's result
    pipe holding half a message, on which the parent's executor blocks for ever (while a
    send that nobody reads any more never ends). An idle worker leaves when the pool
    shuts down. The grace runs in a run too: an exception raised while numba's compiled
    code is being loaded is inside a ctypes callback, which prints and swallows it, and the
    worker would fly on and then block for ever on the broken pool's queue."""
    if _WORKER.get("grace_over"):
        _die(signum)
    if not _WORKER.get("stop"):
        _WORKER["stop"] = signum
        timer = threading.Timer(STOP_GRACE_S, _end_grace, (signum,))
        timer.daemon = True  # a worker leaving with the pool does not wait for it
        timer.start()
    if _WORKER.get("flying"):
        _WORKER["flying"] = False  # a second SIGTERM, while the log is finalised, is not raised again
        raise Terminated("SIGTERM: the campaign's worker pool was stopped")


def _worker_unraisable(info):
    """In a worker: a Terminated raised inside a ctypes callback (numba loading compiled
    code, _worker_sigterm) cannot propagate; the grace timer ends the worker instead, so
    it is expected, not printed as a traceback on the campaign's stderr (a clean-clone CI
    run of the SIGTERM test caught one). Anything else is reported as usual."""
    if isinstance(info.exc_value, Terminated):
        return
    sys.__unraisablehook__(info)


def _end_grace(signum):
    """Timer thread: the worker has not left; the signal again, to the main thread (the
    only one that may reset a handler, and the one blocked in a send), now to die of it."""
    _WORKER["grace_over"] = True
    signal.pthread_kill(threading.main_thread().ident, signum)


def _die(signum):
    """End this process by `signum` with its default action (the parent reads the signal
    from the exit code)."""
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)


def _worker_fly(task):
    w = _WORKER
    if w.get("stop"):  # before the track names the task: the pool is going down, it is not to blame
        _die(w["stop"])
    try:
        w["flying"] = True
        w["track"].write_text(f"{task.run_index} {task.table}")  # read by the parent only if this process dies
        doomed = _test_kill_armed(task, w["out_dir"], w["test_kill"])
        result = _fly_one(w["scn"], w["env"], w["env_path"], w["out_dir"], task, w["scn"].raw["logging"]["rerun"])
    except Terminated:  # the log is finalised by now: die of the signal, as the pool expects
        _die(signal.SIGTERM)
    finally:  # a run that raised (no start could be drawn) leaves the worker idle too
        w["flying"] = False
    if doomed:
        _sigkill()
    return result


class _Pool:
    """Local worker processes flying `todo` (pool_context's, started at construction so
    that they start up while the parent opens its logs). `fly(finished)` flies every run; a worker
    that dies breaks the pool: the runs in flight are flown again in a new pool, each death
    counted against the run the dead worker was flying (from its track file), and a run at
    MAX_ATTEMPTS deaths is stored as an error row. `close()` stops: the workers of runs
    still in flight are terminated (SIGTERM) and joined."""

    def __init__(self, workers, scn, env, env_path, out_dir, todo, progress, verified=None):
        self.workers, self.scn, self.env, self.progress = min(workers, len(todo)), scn, env, progress
        # the test hook's setting read here: a forked worker has its forkserver's environment
        self.initargs = (scn, env_path, out_dir, verified, os.environ.get(TEST_KILL_ENV), _code_origins())
        self.queue, self.deaths = list(reversed(todo)), {}
        self.pool, self.pending = None, {}
        self.tracks = tempfile.TemporaryDirectory(prefix="glideback-pool-")
        try:
            self._start()
        except BaseException:
            self.close()
            raise

    def _start(self):
        self.pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=pool_context(),
                                        initializer=_init_worker, initargs=(*self.initargs, self.tracks.name))
        self._fill()

    def _fill(self):
        while self.queue and len(self.pending) < IN_FLIGHT_PER_WORKER * self.workers:
            future = self.pool.submit(_worker_fly, self.queue[-1])
            self.pending[future] = self.queue.pop()

    def fly(self, finished):
        while True:
            broken = self._drain(finished)
            if broken is None:
                return
            in_flight, dead, stored, shutdown_s = broken
            blamed = {task: how for task, how in dead.items() if task in in_flight}
            if not blamed and not stored:
                raise RuntimeError(f"worker processes died before flying any run ({_tasks(in_flight)} in flight); "
                                   "the finished runs are stored, and --resume with --workers 1 flies the rest in "
                                   "this process")
            for task, how in blamed.items():
                self.deaths.setdefault(task, []).append(how)
            retry = []
            for task in in_flight:
                if len(self.deaths.get(task, ())) >= MAX_ATTEMPTS:
                    finished(task, _lost_row(self.scn, self.env, task.run_index,
                                             _death_story(task, self.deaths[task], "process pool")), None)
                else:
                    retry.append(task)
            self.queue.extend(reversed(retry))
            how = "; ".join(f"{task}: {how}" for task, how in sorted(blamed.items())) or "between runs"
            self.progress(f"a worker process died ({how}); pool shut down in {shutdown_s:.2f} s, "
                          f"{_tasks(retry)} flown again in a new pool")
            if not self.queue:
                return
            self._start()

    def _drain(self, finished):
        """Store the results of this pool's runs as they come, refilling it from the queue.
        -> None when every run is stored, or, when the pool breaks: (runs in flight, {run a
        dead worker was flying: how it died}, runs stored by this pool, seconds to shut the
        broken pool down)."""
        stored = 0
        try:
            while self.pending:
                ready, _ = wait(self.pending, return_when=FIRST_COMPLETED)
                broken = False
                for future in ready:
                    if isinstance(future.exception(), BrokenProcessPool):
                        broken = True
                        continue
                    result = future.result()  # any other exception (e.g. InputError) stops the campaign
                    finished(self.pending.pop(future), *result)
                    stored += 1
                if broken:
                    raise BrokenProcessPool
                self._fill()
        except BrokenProcessPool:
            t0 = time.monotonic()
            processes = list(self.pool._processes.values())  # the pool forgets them at shutdown
            reaped = self._reap(processes)  # the pool has sent the survivors SIGTERM
            self.pool.shutdown(wait=True)  # joins every worker: the exit codes are final
            in_flight = sorted(self.pending.values())
            self.pool, self.pending = None, {}
            return in_flight, _dead_runs(processes, self.tracks.name, reaped), stored, time.monotonic() - t0
        self.pool.shutdown(wait=True)
        self.pool = None
        return None

    def _reap(self, processes):
        """Wait REAP_AFTER_S for workers sent SIGTERM to leave, then SIGKILL the ones still
        there (a worker stuck where its SIGTERM handler never runs would otherwise hold the
        pool's shutdown, and the campaign, for ever). -> the pids killed. A worker has left
        when its sentinel is ready: joining it here would race the pool's own join of the
        same child (the loser of two waitpid calls reads no exit code, and a worker that had
        died on its own would be taken for a stuck one and its death blamed on no run)."""
        alive = {process.sentinel: process for process in processes}
        deadline = time.monotonic() + REAP_AFTER_S
        while alive and (left := deadline - time.monotonic()) > 0:
            for sentinel in mp_connection.wait(list(alive), left):
                del alive[sentinel]
        for process in alive.values():
            process.kill()
            self.progress(f"worker pid {process.pid} had not left {REAP_AFTER_S:g} s after SIGTERM: killed")
        if alive:
            mp_connection.wait(list(alive))  # the kills have landed: the pool's join returns at once
        return {process.pid for process in alive.values()}

    def close(self):
        """Stop: runs not started are cancelled, workers in a run are terminated (SIGTERM:
        each finalises its run's log and dies), idle ones leave as the pool shuts down."""
        if self.pool is not None:
            processes = list((getattr(self.pool, "_processes", None) or {}).values())
            # the pool's own thread cancels the runs not started (a future cancelled here
            # stays in its list, and when the workers' deaths break the pool, Python 3.11's
            # thread sets an exception on it and dies of InvalidStateError: a traceback on
            # the campaign's stderr, caught by the Ctrl-C test under load)
            self.pool.shutdown(wait=False, cancel_futures=True)
            for process in processes:  # runs in flight are abandoned
                process.terminate()
            self._reap(processes)
            self.pool.shutdown(wait=True)
            self.pool, self.pending = None, {}
        self.tracks.cleanup()


def _tasks(tasks):
    """A list of Tasks for a message: "runs [3, 4]", or each named ("run 3, run 3
    without the controller") where a comparison is flown."""
    if all(task.table == RUNS for task in tasks):
        return f"runs {[task.run_index for task in tasks]}"
    return ", ".join(map(str, tasks))


def _dead_runs(processes, tracks, reaped=()):
    """{Task: how its worker died} for the workers of a broken pool that died on their
    own. The pool terminates (SIGTERM) the survivors once one dies, so SIGTERM deaths are
    counted only when no worker died otherwise; workers killed by _Pool._reap never are."""
    died = {p.pid: p.exitcode for p in processes if p.exitcode not in (0, None) and p.pid not in reaped}
    own = {pid: code for pid, code in died.items() if code != -signal.SIGTERM} or died
    runs = {}
    for pid, code in own.items():
        track = Path(tracks, str(pid))
        text = track.read_text().split() if track.is_file() else []
        if text:  # "K TABLE", written by _worker_fly
            runs[Task(int(text[0]), text[1])] = f"pid {pid} {_exit_name(code)}"
    return runs


def _exit_name(code):
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with code {code}"


def _death_story(task, deaths, where):
    """The traceback column of a run (a Task) lost with its workers."""
    head = (f"{task} was never finished: the {where} worker flying it died on each of its "
            f"{len(deaths)} attempts, so it was not tried again:")
    lines = [head, *(f"  attempt {i}: {how}" for i, how in enumerate(deaths, 1))]
    alone = f"--run {task.run_index}" + (" --without-controller" if task.table == WITHOUT_CONTROLLER else "")
    lines.append("SIGKILL is an outside kill or the kernel's out-of-memory killer; SIGSEGV, SIGBUS or SIGABRT a crash "
                 f"in native code (JSBSim, numba). `glideback fly SCENARIO {alone}` flies it alone in one process.")
    return "\n".join(lines) + "\n"


def _lost_row(scn, env, k, story):
    """The error row of run K, lost with its workers: the start and group drawn as fly_run
    draws them (from (seed, K) alone); the flight's columns NULL (its record died with the
    worker), no interventions and not landed."""
    from testbed.flyrun import RUN_COLUMNS
    from testbed.initial import initial_state
    state0, margin0, group = initial_state(scn, env, k)
    row = dict.fromkeys(RUN_COLUMNS)
    row.update(zip(("h0_ft", "x0_ft", "y0_ft", "v0_fps", "gamma0_rad", "psi0_rad"), map(float, state0)))
    row.update(run_index=int(k), seed=int(scn.raw["campaign"]["seed"]), grp=group, margin0=float(margin0),
               wind_mode=scn.raw["wind_sampling"]["mode"], outcome="error", reason=WORKER_LOST, landed=0,
               interventions=0, intervention_s=0.0, traceback=story)
    return row


def _test_kill_armed(task, out_dir, spec):
    """Test hook, inert unless `spec` ($GLIDEBACK_TEST_KILL_RUN in the campaign's or the
    Dask worker's environment) is set: "K" kills (SIGKILL) the worker flying run K on its
    first attempt, "K:always" on every attempt, "K:without" and "K:without:always" the one
    flying run K without the controller ([controller] compare_without); each kill appends
    the worker's pid to OUT/.test-kills-K (.test-kills-K-without-controller), so a retry
    knows it is one. -> True when this attempt dies: 10 ms into the flight, or at its end."""
    if not spec:
        return False
    run, _, mode = spec.partition(":")
    table = WITHOUT_CONTROLLER if mode.startswith("without") else RUNS
    marker = Path(out_dir, f".test-kills-{run_name(task.run_index, table)}")
    if task.table != table or int(run) != task.run_index or (not mode.endswith("always") and marker.exists()):
        return False
    with marker.open("a") as f:
        f.write(f"{os.getpid()}\n")
    threading.Timer(0.01, _sigkill).start()
    return True


def _sigkill():
    os.kill(os.getpid(), signal.SIGKILL)


_DASK_ENVELOPES = {}
# One run at a time in a Dask worker process: a run's controller shares its policy's and
# envelope's scratch buffers and evaluation cache with every run of the process, and the
# envelope file is written once per process; a worker started with more than one thread
# (dask-jobqueue's default) would fly runs at once on them. The campaign says so at start.
_DASK_RUN_LOCK = threading.Lock()


def _dask_fly(scn, env_bytes, env_sha, out_dir, task):
    """A Dask task: a run (a Task) with the envelope whose file bytes were scattered to the worker
    (loaded once per worker process, checked against its SHA-256), one run at a time per
    process (_DASK_RUN_LOCK)."""
    with _DASK_RUN_LOCK:
        return _dask_fly_locked(scn, env_bytes, env_sha, out_dir, task)


def _dask_fly_locked(scn, env_bytes, env_sha, out_dir, task):
    cached = _DASK_ENVELOPES.get(env_sha)
    if cached is None:
        from testbed import envelope as envelope_mod
        if hashlib.sha256(env_bytes).hexdigest() != env_sha:
            raise ValueError("envelope bytes do not match their SHA-256")
        # this process's own file (no other process reads it), loaded and checked (the
        # SHA-256 above covers the transfer only: a resumed campaign's envelope.npz is a
        # file the client has not verified), then removed: its arrays are mapped or read by
        # then, and a worker host's temporary folder would otherwise keep every campaign's
        # envelope (450 MB on quickstart.toml). The runs' logs keep its name as metadata.
        env_path = Path(tempfile.gettempdir()) / f"glideback-envelope-{env_sha[:16]}-{os.getpid()}.npz"
        env_path.write_bytes(env_bytes)
        try:
            env = envelope_mod.load(env_path)
        finally:
            try:
                env_path.unlink(missing_ok=True)
            except OSError:  # a platform that cannot remove a mapped file keeps it
                pass
        cached = _DASK_ENVELOPES[env_sha] = (env, env_path)
    env, env_path = cached
    doomed = _test_kill_armed(task, out_dir, os.environ.get(TEST_KILL_ENV))
    # a task cancelled on the cluster may still be flying its run while its resubmission
    # does (Dask cannot stop a running task): each attempt writes its own log until done
    result = _fly_one(scn, env, env_path, out_dir, task, scn.raw["logging"]["rerun"], uuid.uuid4().hex[:12])
    if doomed:
        _sigkill()
    return result


def _fly_dask(address, security, scn, env, env_path, out_dir, todo, finished, progress):
    """Fly `todo` on a Dask cluster (`security`: dask_security's). The scheduler itself
    moves the runs of a lost worker to the others, and gives up on one (KilledWorker)
    after its workers died `distributed.scheduler.allowed-failures` + 1 times (default
    3 + 1; Dask blames every run sent to a dying worker, not only the one it was flying). A run given up on, or
    whose future was cancelled, is submitted again, and stored as an error row at
    MAX_ATTEMPTS losses."""
    try:
        from distributed import Client, KilledWorker
        from distributed import wait as dask_wait
    except ImportError:
        raise InputError("--scheduler needs Dask: python -m pip install 'dask[distributed]'") from None
    try:
        client = Client(address, timeout="30s", security=security)
    except (OSError, TimeoutError) as exc:
        hint = " (a TLS handshake refused: are the credentials those of the cluster?)" if security else ""
        raise InputError(f"--scheduler {address}: cannot reach the Dask scheduler ({exc}){hint}") from None
    with client:
        data = env_path.read_bytes()
        # a task, not scattered data: the scheduler recomputes it if every worker holding it dies
        env_future, sha = client.submit(bytes, data, pure=False), hashlib.sha256(data).hexdigest()
        target = str(out_dir.resolve())  # the workers' working folders are not ours
        runs, losses = {}, {}

        def submit(task):
            future = client.submit(_dask_fly, scn, env_future, sha, target, task, pure=False)
            runs[future] = task
            return future

        queue = list(reversed(todo))
        threads = client.nthreads()
        if any(n > 1 for n in threads.values()):
            progress(f"note: Dask workers with more than one thread ({max(threads.values())}) fly one run at a "
                     "time each; start them with --nthreads 1 and --nworkers N for N runs at once")
        window = IN_FLIGHT_PER_WORKER * max(1, sum(threads.values()))
        pending = {submit(queue.pop()) for _ in range(min(window, len(queue)))}
        watch = _NoWorkers(client, address, scn.raw["cluster"]["no_workers_timeout_s"])
        try:
            while pending:
                try:
                    done, _ = dask_wait(list(pending), timeout=CLUSTER_POLL_S, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    done = ()
                except CancelledError:  # Dask's wait raises when one is cancelled (e.g. a scheduler reconnect)
                    done = [future for future in pending if future.status != "pending"]
                watch.check(bool(done))
                for future in done:
                    pending.discard(future)
                    task = runs.pop(future)
                    try:
                        result = future.result(timeout=RESULT_FETCH_S)
                    except TimeoutError:
                        # finished, then lost with the worker that held it (killed by a later run)
                        # before we fetched it: Dask waits to recompute it, perhaps for ever (a
                        # clean-clone CI run hung here 600 s); not the run's failure, so flown again
                        future.cancel()
                        progress(f"{task}: its result was lost with its Dask worker; submitted again")
                        pending.add(submit(task))
                        continue
                    except (KilledWorker, CancelledError) as exc:
                        losses.setdefault(task, []).append("".join(traceback.format_exception_only(exc)).strip())
                        if len(losses[task]) < MAX_ATTEMPTS:
                            lost = "worker was lost" if isinstance(exc, KilledWorker) else "task was cancelled"
                            progress(f"{task}: its Dask {lost} ({type(exc).__name__}); submitted again")
                            pending.add(submit(task))
                            continue
                        result = (_lost_row(scn, env, task.run_index, _death_story(task, losses[task], "Dask")), None)
                    finished(task, *result)
                    if queue:
                        pending.add(submit(queue.pop()))
        except BaseException:
            client.cancel(list(pending))
            raise


class ClusterLost(RuntimeError):
    """The Dask cluster has had no worker for [cluster] no_workers_timeout_s: the campaign
    stops as on a signal (finished runs kept, --resume flies the rest)."""


class _NoWorkers:
    """Watches a Dask client's cluster between results: raises ClusterLost once it has had
    no worker (or its scheduler has not answered) for `timeout_s` with no run finishing."""

    def __init__(self, client, address, timeout_s):
        self.client, self.address, self.timeout_s = client, address, timeout_s
        self.since = None

    def check(self, progressed):
        if progressed or self._workers():
            self.since = None
            return
        now = time.monotonic()
        self.since = self.since if self.since is not None else now
        if now - self.since >= self.timeout_s:
            raise ClusterLost(f"the Dask cluster at {self.address} has had no worker for {self.timeout_s:g} s "
                              "([cluster] no_workers_timeout_s)")

    def _workers(self):
        try:
            return len(self.client.nthreads())
        except (OSError, TimeoutError):  # the scheduler is unreachable: no worker of ours either
            return 0


# Dask config keys of the client's TLS credentials, by [cluster] key of the scenario
TLS_CONFIG = {"tls_ca_file": "distributed.comm.tls.ca-file", "tls_cert_file": "distributed.comm.tls.client.cert",
              "tls_key_file": "distributed.comm.tls.client.key"}
_SECURITY_FIELD = {"tls_ca_file": "tls_ca_file", "tls_cert_file": "tls_client_cert", "tls_key_file": "tls_client_key"}


def dask_security(address, scn):
    """The distributed.Security of the client for the scheduler `address`: None for a
    plain address; for tls://, the scenario's [cluster] tls_* files where given, the rest
    from Dask's config (which reads DASK_DISTRIBUTED__COMM__TLS__CA_FILE,
    ..._CLIENT__CERT and ..._CLIENT__KEY from the environment), encryption required.
    Raises InputError, naming the key, for credentials that are missing or do not load,
    or given for an address that is not tls://."""
    try:
        import dask
        from distributed.security import Security
    except ImportError:
        raise InputError("--scheduler needs Dask: python -m pip install 'dask[distributed]'") from None
    tls = address.startswith("tls://")
    if scn.tls_files and not tls:
        raise InputError(f"{scn.source}: [cluster] {', '.join(scn.tls_files)}: TLS credentials given, but "
                         f"--scheduler {address} is not a tls:// address (expected tls://HOST:PORT)")
    if not tls:
        return None
    files, where = {}, {}
    for key, config in TLS_CONFIG.items():
        if key in scn.tls_files:
            files[key], where[key] = scn.tls_files[key], f"{scn.source}: [cluster] {key}"
        elif dask.config.get(config, None):
            files[key], where[key] = str(dask.config.get(config)), f"Dask config {config}"
    missing = [k for k in ("tls_ca_file", "tls_cert_file") if k not in files]
    if missing:
        raise InputError(f"--scheduler {address}: no TLS {' or '.join(missing)} for the client: set "
                         + " and ".join(f"[cluster] {k} in {scn.source}" for k in missing)
                         + ", or Dask's " + " and ".join(TLS_CONFIG[k] for k in missing) + " (environment "
                         + " and ".join(_env_name(TLS_CONFIG[k]) for k in missing) + ")")
    for key, f in files.items():
        if not Path(f).is_file():
            raise InputError(f"{where[key]}: file {f!r} not found (expected a PEM file)")
    context = ssl.create_default_context(ssl.Purpose.SERVER_AUTH)
    try:
        context.load_verify_locations(cafile=files["tls_ca_file"])
    except (ssl.SSLError, ValueError) as exc:
        raise InputError(f"{where['tls_ca_file']}: {files['tls_ca_file']}: not a PEM certificate ({exc})") from None
    try:
        context.load_cert_chain(files["tls_cert_file"], files.get("tls_key_file"))
    except (ssl.SSLError, ValueError) as exc:
        keys = " and ".join(where[k] for k in ("tls_cert_file", "tls_key_file") if k in where)
        raise InputError(f"{keys}: the client certificate does not load ({exc}; expected a PEM certificate and "
                         "its private key, in the one file or in tls_key_file)") from None
    return Security(require_encryption=True, **{_SECURITY_FIELD[k]: f for k, f in files.items()})


def _env_name(config):
    """The environment variable Dask reads for a config key."""
    return "DASK_" + "__".join(part.upper().replace("-", "_") for part in config.split("."))


class _Progress:
    """A progress line per finished run: a bar, runs stored of total, landed so far, ETA
    from this session's rate, and the run's result."""

    WIDTH = 20

    def __init__(self, total, stored, landed, out, unit="runs"):
        """landed: {table: runs landed already stored}, for each table the campaign fills;
        unit: what total counts ("flights" with [controller] compare_without)."""
        self.total, self.stored, self.landed, self.out, self.unit = total, stored, dict(landed), out, unit
        self.flown, self.started = 0, time.monotonic()

    def update(self, task, row):
        self.flown += 1
        self.stored += 1
        self.landed[task.table] += 1 if row["landed"] else 0
        elapsed = time.monotonic() - self.started
        eta = (self.total - self.stored) * elapsed / self.flown
        fill = round(self.WIDTH * self.stored / self.total)
        landed = f"{self.landed[RUNS]} landed" + (f", {self.landed[WITHOUT_CONTROLLER]} without the controller"
                                                  if WITHOUT_CONTROLLER in self.landed else "")
        self.out(f"[{'#' * fill}{'.' * (self.WIDTH - fill)}] {self.stored}/{self.total} {self.unit}, "
                 f"{landed}, ETA {_clock(eta)} | {_describe(row, task)}")


def _describe(row, task):
    m = row["margin0"]
    margin = "off the grid" if m is None or math.isnan(m) else f"margin {m:+.3f}"
    what = f"{task} ({row['grp']}, {margin}): {row['outcome']}"
    if row["reason"]:
        what += f" ({row['reason']})"
    if row["td_x_ft"] is not None:
        what += (f", touchdown x {row['td_x_ft']:.0f} ft, y {row['td_y_ft']:.0f} ft, sink {row['td_sink_fps']:.1f} ft/s, "
                 f"{row['td_speed_fps'] / FPS_PER_KT:.0f} kt")
    return what + f", {row['interventions']} interventions"


def _clock(seconds):
    seconds = round(seconds)
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def _stderr(line):
    print(line, file=sys.stderr, flush=True)


_STOP = {"atomic": False, "pending": 0}


def _on_stop_signal(signum, _frame):
    signal.signal(signum, signal.SIG_DFL)  # a second signal of the same kind stops at once
    if _STOP["atomic"]:
        _STOP["pending"] = signum
    else:
        _raise_stop(signum)


def _raise_stop(signum):
    if signum == signal.SIGTERM:
        raise Terminated("SIGTERM")
    raise KeyboardInterrupt


@contextlib.contextmanager
def _atomic():
    """A block that a signal handled by _stop_signals does not cut short: the signal's
    exception is raised when the block ends."""
    _STOP["atomic"] = True
    try:
        yield
    finally:
        _STOP["atomic"] = False
    if _STOP["pending"]:
        signum, _STOP["pending"] = _STOP["pending"], 0
        _raise_stop(signum)


@contextlib.contextmanager
def _stop_signals():
    """While inside: SIGINT raises KeyboardInterrupt and SIGTERM raises Terminated in the
    main thread (outside _atomic blocks), once each; the previous handlers come back after."""
    previous = {sig: signal.signal(sig, _on_stop_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def cli(args):
    """`glideback campaign`: exit 0 when every run is stored (the summary on stdout),
    128 + the signal (130 for SIGINT, 143 for SIGTERM) when stopped by one, EXIT_CLUSTER_LOST
    when its Dask cluster had no worker for too long."""
    with _stop_signals():
        try:
            result = run_campaign(args.scenario, args.out, workers=args.workers, scheduler=args.scheduler,
                                  resume=args.resume)
        except KeyboardInterrupt as exc:  # before the flying began, or in the report after it
            sig = signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT
            _stderr(f"glideback campaign: stopped by {sig.name} before its runs were flown or while writing its "
                    "report; the rows stored are kept (--resume flies any missing run, `glideback report DIR` "
                    "rebuilds the report)")
            return 128 + sig
    if result.cluster_lost:
        return EXIT_CLUSTER_LOST
    if result.interrupted:
        return 128 + (result.stop_signal or signal.SIGINT)
    print((result.out_dir / "summary.md").read_text(encoding="utf-8"))
    return 0
