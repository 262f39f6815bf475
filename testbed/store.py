"""The results store of a campaign: one SQLite file, `results.sqlite`, in its output folder.

Table `runs` holds one row per finished run (columns COLUMNS, primary key run_index, so a
run can never be stored twice); every row is committed on its own, in WAL mode, so a
crash or Ctrl-C loses no finished run and `--resume` flies only the missing indices.
A scenario with [controller] compare_without also flies every run with the controller
off: those rows go to table `runs_without_controller` (WITHOUT_CONTROLLER), the same
columns, so that `runs` holds the scenario as written whether or not it is compared (a
store of an earlier version has no such table, and reads as one with no such rows).
Table `campaign` holds one row describing what made the runs: the scenario's text and
its SHA-256, the seed, the run count, the code version and the start time (UTC), so a
store is never resumed with a different scenario. Units are those of the row schema
(ft, ft/s, rad, s). Any SQLite client reads the file; `export_csv` writes it as CSV.
"""

import csv
import math
import sqlite3
from pathlib import Path

from testbed.errors import InputError

FILENAME = "results.sqlite"

# The row schema (docs/interfaces: a results row), in order, with its SQLite type.
COLUMNS = {
    "run_index": "INTEGER PRIMARY KEY", "seed": "INTEGER", "grp": "TEXT",
    "h0_ft": "REAL", "x0_ft": "REAL", "y0_ft": "REAL", "v0_fps": "REAL", "gamma0_rad": "REAL",
    "psi0_rad": "REAL", "margin0": "REAL",
    "wind_mode": "TEXT", "wind_mean_wx_fps": "REAL", "wind_mean_wy_fps": "REAL", "wind_max_fps": "REAL",
    "outcome": "TEXT", "reason": "TEXT",
    "td_t_s": "REAL", "td_x_ft": "REAL", "td_y_ft": "REAL", "td_sink_fps": "REAL",
    "td_speed_fps": "REAL", "td_psi_rad": "REAL",
    "ok_sink": "INTEGER", "ok_speed": "INTEGER", "ok_x": "INTEGER", "ok_y": "INTEGER",
    "ok_heading": "INTEGER", "ok_contact": "INTEGER", "landed": "INTEGER",
    "interventions": "INTEGER", "intervention_s": "REAL", "min_margin": "REAL",
    "sim_s": "REAL", "steps": "INTEGER", "wall_s": "REAL", "jsbsim_s": "REAL", "traceback": "TEXT",
}
# The tables of runs: the scenario as written, and its runs flown again with the controller
# off ([controller] compare_without)
RUNS, WITHOUT_CONTROLLER = "runs", "runs_without_controller"
TABLES = (RUNS, WITHOUT_CONTROLLER)
# Where a table's runs keep their MCAP logs, under the campaign folder
LOG_FOLDERS = {RUNS: "runs", WITHOUT_CONTROLLER: "runs-without-controller"}


def tables_of(raw):
    """The tables a campaign of the scenario values `raw` (Scenario.raw, or validated
    from a store's scenario text) fills: RUNS, and WITHOUT_CONTROLLER with [controller]
    compare_without."""
    return (RUNS, WITHOUT_CONTROLLER) if raw["controller"]["compare_without"] else (RUNS,)


def run_name(run_index, table=RUNS):
    """A run's name in logs and messages: "K", or "K-without-controller" for the run
    flown again with the controller off."""
    return f"{run_index}" if table == RUNS else f"{run_index}-without-controller"


# Columns that measure the machine, not the flight: they differ between identical runs.
TIMING_COLUMNS = ("wall_s", "jsbsim_s")

_CAMPAIGN = {"name": "TEXT", "scenario_path": "TEXT", "scenario_text": "TEXT", "scenario_sha256": "TEXT",
             "seed": "INTEGER", "runs": "INTEGER", "code_version": "TEXT", "envelope_key": "TEXT",
             "started_utc": "TEXT"}


class Store:
    """An open results store. `Store.create(path, campaign)` makes a new one (the file must
    not exist), `Store.open(path)` opens an existing one."""

    def __init__(self, path, connection):
        self.path = Path(path)
        self._db = connection

    @classmethod
    def create(cls, path, campaign):
        """A new store at `path` with the campaign row `campaign` (a dict with the keys of
        the campaign table)."""
        path = Path(path)
        if path.exists():
            raise FileExistsError(f"{path}: a results store already exists")
        missing = set(_CAMPAIGN) - set(campaign)
        if missing:
            raise ValueError(f"campaign record lacks {', '.join(sorted(missing))}")
        db = _connect(path)
        with db:
            for table in TABLES:
                db.execute(f"CREATE TABLE {table} ({', '.join(f'{c} {t}' for c, t in COLUMNS.items())})")
            db.execute(f"CREATE TABLE campaign (id INTEGER PRIMARY KEY CHECK (id = 1), "
                       f"{', '.join(f'{c} {t} NOT NULL' for c, t in _CAMPAIGN.items())})")
            db.execute(f"INSERT INTO campaign (id, {', '.join(_CAMPAIGN)}) VALUES (1, {', '.join('?' * len(_CAMPAIGN))})",
                       [campaign[c] for c in _CAMPAIGN])
        return cls(path, db)

    @classmethod
    def open(cls, path):
        """The existing store at `path`; InputError if it is missing or not a store."""
        path = Path(path)
        if not path.is_file():
            raise InputError(f"{path}: no results store (expected the {FILENAME} a campaign writes)")
        try:
            db = _connect(path)
        except sqlite3.DatabaseError as exc:
            raise InputError(f"{path}: not a readable SQLite results store ({exc})") from None
        try:
            tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
            if not {"runs", "campaign"} <= tables:
                raise InputError(f"{path}: not a results store (no runs and campaign tables)")
            for table in TABLES:
                columns = [r[1] for r in db.execute(f"PRAGMA table_info({table})")]
                if columns != list(COLUMNS) and (columns or table == RUNS):
                    raise InputError(f"{path}: the {table} table has columns {columns}, expected {list(COLUMNS)}")
        except sqlite3.DatabaseError as exc:
            db.close()
            raise InputError(f"{path}: not a readable SQLite results store ({exc})") from None
        except InputError:
            db.close()
            raise
        return cls(path, db)

    def _table(self, table):
        """table, checked: one of TABLES."""
        if table not in TABLES:
            raise ValueError(f"no table {table!r} of runs (expected one of {', '.join(TABLES)})")
        return table

    def _has(self, table):
        return self._db.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?",
                                (self._table(table),)).fetchone() is not None

    def campaign(self):
        """The campaign row as a dict."""
        cur = self._db.execute(f"SELECT {', '.join(_CAMPAIGN)} FROM campaign WHERE id = 1")
        return dict(zip(_CAMPAIGN, cur.fetchone()))

    def add(self, row, table=RUNS):
        """Insert one run's row into `table` (RUNS, or WITHOUT_CONTROLLER for the run flown
        again with the controller off) and commit it. A run index already stored there
        raises ValueError (the store never holds a duplicate)."""
        unknown = set(row) - set(COLUMNS)
        missing = set(COLUMNS) - set(row)
        if unknown or missing:
            raise ValueError(f"row of run {row.get('run_index')}: unknown columns {sorted(unknown)}, "
                             f"missing columns {sorted(missing)}")
        try:
            with self._db:
                self._db.execute(f"INSERT INTO {self._table(table)} ({', '.join(COLUMNS)}) "
                                 f"VALUES ({', '.join('?' * len(COLUMNS))})", [_sql_value(row[c]) for c in COLUMNS])
        except sqlite3.IntegrityError:
            raise ValueError(f"{self.path}: run {row['run_index']} is already stored in {table}") from None

    def done(self, table=RUNS):
        """The set of run indices stored in `table`."""
        if not self._has(table):
            return set()
        return {r[0] for r in self._db.execute(f"SELECT run_index FROM {table}")}

    def rows(self, table=RUNS):
        """Every row stored in `table` (dicts keyed by COLUMNS), in run-index order."""
        if not self._has(table):
            return []
        cur = self._db.execute(f"SELECT {', '.join(COLUMNS)} FROM {table} ORDER BY run_index")
        return [dict(zip(COLUMNS, r)) for r in cur]

    def export_csv(self, path, table=RUNS):
        """Write every row of `table`, in run-index order, to a CSV file with a header
        line; NULL is an empty field. Returns the path."""
        path = Path(path)
        tmp = path.with_name(path.name + ".part")
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(COLUMNS)
            for row in self.rows(table):
                w.writerow(["" if row[c] is None else row[c] for c in COLUMNS])
        tmp.replace(path)
        return path

    def close(self):
        self._db.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def _connect(path):
    db = sqlite3.connect(path, timeout=30.0)
    db.execute("PRAGMA journal_mode = WAL")
    db.execute("PRAGMA synchronous = NORMAL")  # WAL + NORMAL: a committed row survives a process crash
    return db


def _sql_value(v):
    """numpy scalars and bools as plain Python numbers; NaN as NULL (SQLite stores NaN as NULL anyway)."""
    if v is None or isinstance(v, (str, int, float)) and not isinstance(v, bool):
        return None if isinstance(v, float) and math.isnan(v) else v
    if isinstance(v, bool):
        return int(v)
    if hasattr(v, "item"):
        return _sql_value(v.item())
    raise TypeError(f"cannot store {type(v).__name__} {v!r}")
