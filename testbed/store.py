"""The results store of a campaign: one SQLite file, `results.sqlite`, in its output folder.

Table `runs` holds one row per finished run (columns COLUMNS, primary key run_index, so a
run can never be stored twice); every row is committed on its own, in WAL mode, so a
crash or Ctrl-C loses no finished run and `--resume` flies only the missing indices.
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
            db.execute(f"CREATE TABLE runs ({', '.join(f'{c} {t}' for c, t in COLUMNS.items())})")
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
            columns = [r[1] for r in db.execute("PRAGMA table_info(runs)")]
            if columns != list(COLUMNS):
                raise InputError(f"{path}: the runs table has columns {columns}, expected {list(COLUMNS)}")
        except sqlite3.DatabaseError as exc:
            db.close()
            raise InputError(f"{path}: not a readable SQLite results store ({exc})") from None
        except InputError:
            db.close()
            raise
        return cls(path, db)

    def campaign(self):
        """The campaign row as a dict."""
        cur = self._db.execute(f"SELECT {', '.join(_CAMPAIGN)} FROM campaign WHERE id = 1")
        return dict(zip(_CAMPAIGN, cur.fetchone()))

    def add(self, row):
        """Insert one run's row and commit it. A run index already stored raises
        ValueError (the store never holds a duplicate)."""
        unknown = set(row) - set(COLUMNS)
        missing = set(COLUMNS) - set(row)
        if unknown or missing:
            raise ValueError(f"row of run {row.get('run_index')}: unknown columns {sorted(unknown)}, "
                             f"missing columns {sorted(missing)}")
        try:
            with self._db:
                self._db.execute(f"INSERT INTO runs ({', '.join(COLUMNS)}) VALUES ({', '.join('?' * len(COLUMNS))})",
                                 [_sql_value(row[c]) for c in COLUMNS])
        except sqlite3.IntegrityError:
            raise ValueError(f"{self.path}: run {row['run_index']} is already stored") from None

    def done(self):
        """The set of run indices stored."""
        return {r[0] for r in self._db.execute("SELECT run_index FROM runs")}

    def rows(self):
        """Every stored row (dicts keyed by COLUMNS), in run-index order."""
        cur = self._db.execute(f"SELECT {', '.join(COLUMNS)} FROM runs ORDER BY run_index")
        return [dict(zip(COLUMNS, r)) for r in cur]

    def export_csv(self, path):
        """Write every row, in run-index order, to a CSV file with a header line; NULL
        is an empty field. Returns the path."""
        path = Path(path)
        tmp = path.with_name(path.name + ".part")
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(COLUMNS)
            for row in self.rows():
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
