"""The results store: one committed row per run, never a duplicate, readable by any SQLite
client and as CSV. Rows here are synthetic: this tests the store, not flights."""

import csv
import math
import sqlite3

import numpy as np
import pytest

from testbed.errors import InputError
from testbed.store import COLUMNS, RUNS, WITHOUT_CONTROLLER, Store, run_name

CAMPAIGN = dict(name="t", scenario_path="/x/t.toml", scenario_text='name = "t"\n', scenario_sha256="ab" * 32,
                seed=7, runs=5, code_version="0.1.0+abc", envelope_key="k" * 64, started_utc="2025-01-01T00:00:00+00:00")


def row(k, **changes):
    r = {c: 0.0 for c in COLUMNS}
    r.update(run_index=k, seed=7, grp="inside", wind_mode="sampled", outcome="landed", reason="", traceback="",
             ok_sink=1, ok_speed=1, ok_x=1, ok_y=1, ok_heading=1, ok_contact=1, landed=1, interventions=0, steps=10,
             h0_ft=1000.0 + k, margin0=0.1 * k)
    r.update(changes)
    return r


def test_rows_are_committed_one_by_one_and_read_back(tmp_path):
    path = tmp_path / "results.sqlite"
    with Store.create(path, CAMPAIGN) as store:
        store.add(row(2))
        # Another connection (any SQLite client) sees the committed row while the store is open.
        other = sqlite3.connect(path)
        assert other.execute("SELECT run_index, h0_ft FROM runs").fetchall() == [(2, 1002.0)]
        store.add(row(0, td_x_ft=None, td_sink_fps=np.float64(3.5), steps=np.int64(12), landed=False,
                      min_margin=math.nan))
        assert other.execute("SELECT count(*) FROM runs").fetchone() == (2,)
        other.close()
    with Store.open(path) as store:
        assert store.campaign() == CAMPAIGN
        assert store.done() == {0, 2}
        rows = store.rows()
    assert [r["run_index"] for r in rows] == [0, 2]
    assert rows[0]["td_x_ft"] is None and rows[0]["td_sink_fps"] == 3.5 and rows[0]["steps"] == 12
    assert rows[0]["landed"] == 0 and rows[0]["min_margin"] is None  # NaN is stored as NULL
    assert rows[1] == row(2)


def test_never_a_duplicate_row(tmp_path):
    with Store.create(tmp_path / "r.sqlite", CAMPAIGN) as store:
        store.add(row(1))
        with pytest.raises(ValueError, match="run 1 is already stored"):
            store.add(row(1, h0_ft=5.0))
        assert store.rows() == [row(1)]
    # The schema itself refuses a duplicate, whoever writes to the file.
    db = sqlite3.connect(tmp_path / "r.sqlite")
    with pytest.raises(sqlite3.IntegrityError):
        db.execute("INSERT INTO runs (run_index) VALUES (1)")


def test_bad_rows_and_files_are_refused(tmp_path):
    with Store.create(tmp_path / "r.sqlite", CAMPAIGN) as store:
        with pytest.raises(ValueError, match="unknown columns \\['colour'\\]"):
            store.add({**row(0), "colour": "red"})
        bad = row(0)
        del bad["landed"]
        with pytest.raises(ValueError, match="missing columns \\['landed'\\]"):
            store.add(bad)
        assert store.done() == set()
    with pytest.raises(FileExistsError):
        Store.create(tmp_path / "r.sqlite", CAMPAIGN)
    with pytest.raises(InputError, match="no results store"):
        Store.open(tmp_path / "missing.sqlite")
    (tmp_path / "junk.sqlite").write_bytes(b"not a database at all" * 10)
    with pytest.raises(InputError, match="junk.sqlite"):
        Store.open(tmp_path / "junk.sqlite")


def test_csv_export(tmp_path):
    with Store.create(tmp_path / "r.sqlite", CAMPAIGN) as store:
        for k in (3, 1):
            store.add(row(k, td_x_ft=None if k == 3 else -12.5))
        path = store.export_csv(tmp_path / "results.csv")
    with open(path, newline="") as f:
        lines = list(csv.DictReader(f))
    assert list(lines[0]) == list(COLUMNS)
    assert [r["run_index"] for r in lines] == ["1", "3"]
    assert lines[0]["td_x_ft"] == "-12.5" and lines[1]["td_x_ft"] == ""


def test_the_runs_without_the_controller_have_a_table_of_their_own(tmp_path):
    """[controller] compare_without: run K flown again with the controller off goes to
    table runs_without_controller, its run index unique there too, beside (not instead
    of) run K of table runs; each table reads back and exports alone."""
    path = tmp_path / "r.sqlite"
    with Store.create(path, CAMPAIGN) as store:
        store.add(row(1))
        store.add(row(1, landed=0, outcome="failure"), WITHOUT_CONTROLLER)
        store.add(row(3, landed=0), WITHOUT_CONTROLLER)
        with pytest.raises(ValueError, match="run 1 is already stored in runs_without_controller"):
            store.add(row(1), WITHOUT_CONTROLLER)
        with pytest.raises(ValueError, match="no table 'elsewhere'"):
            store.add(row(2), "elsewhere")
    with Store.open(path) as store:
        assert store.done() == store.done(RUNS) == {1} and store.done(WITHOUT_CONTROLLER) == {1, 3}
        assert store.rows(WITHOUT_CONTROLLER) == [row(1, landed=0, outcome="failure"), row(3, landed=0)]
        lines = store.export_csv(tmp_path / "off.csv", WITHOUT_CONTROLLER).read_text().splitlines()
    assert len(lines) == 3 and lines[1].startswith("1,")
    assert (run_name(4), run_name(4, WITHOUT_CONTROLLER)) == ("4", "4-without-controller")


def test_a_store_without_the_second_table_reads_as_one_with_no_such_rows(tmp_path):
    """A store of an earlier version (no runs_without_controller table) still opens, for
    `glideback report` and --resume: the table reads empty."""
    path = tmp_path / "old.sqlite"
    with Store.create(path, CAMPAIGN) as store:
        store.add(row(0))
    db = sqlite3.connect(path)
    db.execute("DROP TABLE runs_without_controller")
    db.commit()
    db.close()
    with Store.open(path) as store:
        assert store.done() == {0} and store.done(WITHOUT_CONTROLLER) == set() and store.rows(WITHOUT_CONTROLLER) == []
