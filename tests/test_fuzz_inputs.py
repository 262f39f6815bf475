"""Fuzzed bad inputs (hypothesis): scenario files, wind CSVs, envelope files and aircraft XML
with random byte corruptions and random structured edits. Every loader must either
succeed or raise InputError whose message names the file; never another exception, and
a command given a bad input must leave no output behind. Starting points are the shipped
files (scenarios/*.toml, the default wind table, aircraft/rlv/rlv.xml) and a tiny real
envelope computed once for this module."""

import io
import json
import math
import os
import re
import shutil
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from testbed import envelope, scenario, winds
from testbed.cli import main
from testbed.errors import InputError
from testbed.vehicle import default_vehicle_path, load_vehicle

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))
WIND_CSV = ROOT / "testbed" / "data" / "winds_default.csv"
EXAMPLES = int(os.environ.get("GLIDEBACK_FUZZ_EXAMPLES", "120"))  # per test; raise it for a deeper run
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
TINY = """\
name = "tiny"
[flight_domain]
max_altitude_ft = 1500
min_x_ft = -6000
max_x_ft = 2000
max_abs_y_ft = 3000
[envelope]
slow_speed_axis = false
fast_grid = [9, 9, 9]
slow_grid = [9, 9, 9, 8]
scheme = "first_order"
"""


@st.composite
def corrupted(draw, data):
    """`data` (bytes) with a few random byte flips, insertions, deletions and perhaps a
    truncation."""
    out = bytearray(data)
    for _ in range(draw(st.integers(1, 4))):
        op, where = draw(st.sampled_from(["flip", "insert", "delete", "truncate"])), draw(st.floats(0.0, 1.0))
        i = min(int(where * len(out)), max(len(out) - 1, 0))
        if op == "flip" and out:
            out[i] ^= draw(st.integers(1, 255))
        elif op == "insert":
            out[i:i] = draw(st.binary(min_size=1, max_size=8))
        elif op == "delete":
            del out[i:i + draw(st.integers(1, 16))]
        elif op == "truncate":
            del out[i:]
    return bytes(out)


def check(path, load):
    """load(path): returns its result, or None when it raised an InputError naming the file;
    anything else fails the test."""
    try:
        return load(path)
    except InputError as exc:
        assert str(path) in str(exc), f"the error does not name the file: {exc}"
        return None


# Scenarios ---------------------------------------------------------------------------------

def toml_value(v):
    """A value as TOML (the tests' own small writer: strings, numbers, booleans, arrays,
    inline tables)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"


def toml_document(data):
    top = [f"{json.dumps(k)} = {toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    tables = [f"[{json.dumps(k)}]\n" + "".join(f"{json.dumps(sk)} = {toml_value(sv)}\n" for sk, sv in v.items())
              for k, v in data.items() if isinstance(v, dict)]
    return "\n".join(top) + "\n" + "\n".join(tables)


TEXT = st.text(st.characters(blacklist_categories=("Cs",)), max_size=12)
VALUES = st.recursive(
    st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=True, allow_infinity=True)
    | TEXT | st.sampled_from(["../../etc", "/tmp", "a/b", "..", "default", "nonexistent.csv", "aircraft/rlv", "."]),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(TEXT, inner, max_size=3), max_leaves=6)
SECTIONS = st.sampled_from(sorted(scenario.SCHEMA)) | TEXT


@st.composite
def mutated_scenario(draw):
    """A shipped scenario with random keys set, removed or renamed (TOML text)."""
    data = tomllib.loads(draw(st.sampled_from(SCENARIOS)).read_text())
    for _ in range(draw(st.integers(1, 4))):
        section = draw(SECTIONS)
        keys = sorted(scenario.SCHEMA.get(section, {}))
        key = draw(st.sampled_from(keys) | TEXT if keys else TEXT)
        op = draw(st.sampled_from(["set", "set", "set", "delete", "rename", "replace-section"]))
        table = data if section == "" else data.setdefault(section, {}) if isinstance(data.get(section, {}), dict) else data
        if op == "set":
            table[key] = draw(VALUES)
        elif op == "delete":
            table.pop(key, None)
        elif op == "rename" and key in table:
            table[draw(TEXT)] = table.pop(key)
        elif op == "replace-section":
            data[section or "x"] = draw(VALUES)
    return toml_document(data)


def load_scenario_and_problem(path):
    scn = scenario.load(path)
    assert scn.source == Path(path).resolve()
    envelope.Problem.from_scenario(scn)  # reads the vehicle and the wind table it names
    return scn


@FUZZ
@given(source=st.sampled_from(SCENARIOS), data=st.data())
def test_corrupted_scenario_files(tmp_path, source, data):
    path = tmp_path / source.name
    path.write_bytes(data.draw(corrupted(source.read_bytes())))
    check(path, load_scenario_and_problem)


@FUZZ
@given(text=mutated_scenario())
def test_scenarios_with_random_keys_and_values(tmp_path, text):
    path = tmp_path / "mutated.toml"
    path.write_text(text)
    try:
        tomllib.loads(text)
    except tomllib.TOMLDecodeError:  # the tests' writer cannot spell some keys (e.g. control characters)
        return
    check(path, load_scenario_and_problem)


@settings(max_examples=max(EXAMPLES // 3, 1), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fly_with_a_corrupted_scenario_writes_nothing(tmp_path, data):
    source = data.draw(st.sampled_from(SCENARIOS))
    path = tmp_path / "bad.toml"
    path.write_bytes(data.draw(corrupted(source.read_bytes())))
    if check(path, scenario.load) is not None:
        return  # still a valid scenario: flying it is not this test's business
    out = tmp_path / "out"
    assert main(["fly", str(path), "--run", "0", "--out", str(out)]) == 2
    assert not out.exists()


# Wind tables -------------------------------------------------------------------------------

CELLS = (st.floats(allow_nan=True, allow_infinity=True).map(repr) | TEXT
         | st.sampled_from(["", "1e400", "-0", "nan", "1_000", "0x10", " 5 ", '"3"', "1e308"]))


@st.composite
def mutated_wind(draw):
    """The default wind table with random cells, rows or header names replaced."""
    rows = [line.split(",") for line in WIND_CSV.read_text().splitlines()]
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(rows) - 1))
        op = draw(st.sampled_from(["cell", "cell", "drop-row", "dup-row", "drop-cell", "swap-rows"]))
        if op == "cell":
            rows[i][draw(st.integers(0, len(rows[i]) - 1))] = draw(CELLS)
        elif op == "drop-row":
            del rows[i]
        elif op == "dup-row":
            rows.insert(i, list(rows[i]))
        elif op == "drop-cell" and rows[i]:
            del rows[i][-1]
        elif op == "swap-rows":
            j = draw(st.integers(0, len(rows) - 1))
            rows[i], rows[j] = rows[j], rows[i]
        if not rows:
            break
    return "\n".join(",".join(r) for r in rows) + "\n"


def load_and_sample_wind(path):
    profile = winds.load_profile(path)
    winds.sample_profile(profile, 0)  # what every sampled run does with it
    profile.bound_table(2.0)
    return profile


@FUZZ
@given(data=st.data())
def test_corrupted_wind_tables(tmp_path, data):
    path = tmp_path / "wind.csv"
    path.write_bytes(data.draw(corrupted(WIND_CSV.read_bytes())))
    check(path, load_and_sample_wind)


@FUZZ
@given(text=mutated_wind())
def test_wind_tables_with_random_cells(tmp_path, text):
    path = tmp_path / "wind.csv"
    path.write_text(text)
    check(path, load_and_sample_wind)


# Envelope files ----------------------------------------------------------------------------

class Tiny(tuple):
    def __repr__(self):  # hypothesis prints the fixture with a failing example
        return "<the tiny envelope's bytes and arrays>"


@pytest.fixture(scope="module")
def tiny_envelope(tmp_path_factory):
    """The bytes of a real (tiny, coarse) envelope file and its arrays."""
    folder = tmp_path_factory.mktemp("tiny")
    (folder / "tiny.toml").write_text(TINY)
    problem = envelope.Problem.from_scenario(scenario.load(folder / "tiny.toml"))
    _env, path, _loaded = envelope.compute_or_load(problem, folder / "cache", progress=lambda _m: None)
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    return Tiny((Path(path).read_bytes(), arrays))


def use_envelope(path):
    env = envelope.load(path)
    env.margin(np.array([500.0, -3000.0, 0.0, 350.0, -0.1, 0.0]))
    return env


@FUZZ
@given(data=st.data())
def test_corrupted_envelope_files(tmp_path, tiny_envelope, data):
    raw, _arrays = tiny_envelope
    path = tmp_path / "envelope.npz"
    path.write_bytes(data.draw(corrupted(raw)))
    check(path, use_envelope)


def _edit(a, op, draw):
    if op == "nan" and a.dtype.kind == "f" and a.size:
        a = a.copy()
        a.flat[draw(st.integers(0, a.size - 1))] = np.nan
    elif op == "reshape":
        a = a.reshape(-1)[: max(a.size - 1, 0)]
    elif op == "dtype" and a.dtype.kind in "fiub":
        a = a.astype(draw(st.sampled_from(["<i2", "<f4", "<U3", "|b1", "<c16"])))
    elif op == "text":
        a = np.array(draw(TEXT | st.sampled_from(["{}", "[]", '{"format": 99}', "null", "{\"set\": 1}"])))
    elif op == "drop":
        a = None
    return a


@FUZZ
@given(data=st.data(), rehash=st.booleans())
def test_envelope_files_with_edited_arrays(tmp_path, tiny_envelope, data, rehash):
    """Arrays replaced, reshaped, retyped or dropped; with `rehash`, the edit also fixes the
    file's content hash (a deliberate edit, not a random one), so that the checks behind
    the hash are reached."""
    _raw, arrays = tiny_envelope
    arrays = dict(arrays)
    for _ in range(data.draw(st.integers(1, 3))):
        name = data.draw(st.sampled_from(sorted(arrays)))
        edited = _edit(arrays[name], data.draw(st.sampled_from(["nan", "reshape", "dtype", "text", "drop"])), data.draw)
        if edited is None:
            del arrays[name]
        else:
            arrays[name] = edited
    if rehash:
        arrays["content_hash"] = np.array(envelope._hash_arrays(arrays))
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    path = tmp_path / "envelope.npz"
    path.write_bytes(buffer.getvalue())
    check(path, use_envelope)


@pytest.mark.parametrize("name, dtype, says", [("fast__grid_lo", "<c16", r"is complex \(complex128\)"),
                                               ("fast__grid_lo", "<U3", r"is not numbers \(<U3\)"),
                                               ("slow__values", "<U3", r"is not numbers \(<U3\)")])
def test_an_envelope_with_an_array_of_other_than_real_numbers_is_refused(tmp_path, tiny_envelope, name, dtype, says):
    """A complex or text array, even with a matching content hash, is an error naming it
    (numpy would cast a complex one to real with only a ComplexWarning; a text grid reached
    the first query as a numba typing error; both found by the fuzz test above)."""
    _raw, arrays = tiny_envelope
    arrays = dict(arrays)
    arrays[name] = arrays[name].astype(dtype)
    arrays["content_hash"] = np.array(envelope._hash_arrays(arrays))
    path = tmp_path / "edited.npz"
    np.savez(path, **arrays)
    with pytest.raises(InputError, match=rf"edited.npz: .*array {name} {says}, expected real numbers"):
        envelope.load(path)


def test_envelope_files_never_unpickle(tmp_path, tiny_envelope):
    """An object array in the file (which would need pickle) is refused, not loaded."""
    _raw, arrays = tiny_envelope
    arrays = dict(arrays, meta=np.array([{"format": 1}], dtype=object))
    path = tmp_path / "pickled.npz"
    with zipfile.ZipFile(path, "w") as z:
        for name, a in arrays.items():
            buffer = io.BytesIO()
            np.save(buffer, a, allow_pickle=True)
            z.writestr(f"{name}.npy", buffer.getvalue())
    with pytest.raises(InputError, match="pickled.npz"):
        envelope.load(path)


# Aircraft files ----------------------------------------------------------------------------

NUMBER = re.compile(rb"-?\d+\.?\d*(?:[eE][-+]?\d+)?")


@st.composite
def mutated_aircraft(draw):
    """rlv.xml with random numbers replaced by random text or extreme values."""
    data = default_vehicle_path().read_bytes()
    spans = [m.span() for m in NUMBER.finditer(data)]
    for _ in range(draw(st.integers(1, 4))):
        a, b = draw(st.sampled_from(spans))
        new = draw(CELLS | st.sampled_from(["0", "-1", "1e-300", "-1e30", "&amp;", "<x/>", "]]>"]))
        data = data[:a] + new.encode() + data[b:]
        spans = [m.span() for m in NUMBER.finditer(data)]
    return data


@FUZZ
@given(data=st.data())
def test_corrupted_aircraft_files(tmp_path, data):
    path = tmp_path / "rlv.xml"
    path.write_bytes(data.draw(corrupted(default_vehicle_path().read_bytes())))
    check(path, load_vehicle)


@FUZZ
@given(data=mutated_aircraft())
def test_aircraft_files_with_random_numbers(tmp_path, data):
    path = tmp_path / "rlv.xml"
    path.write_bytes(data)
    vehicle = check(path, load_vehicle)
    if vehicle is not None:  # what loads is physical: positive mass, inertia and geometry
        assert min(vehicle.mass_slug, vehicle.ixx_slugft2, vehicle.iyy_slugft2, vehicle.izz_slugft2,
                   vehicle.S_ft2, vehicle.span_ft, vehicle.chord_ft) > 0.0


def test_aircraft_folder_layout(tmp_path):
    """A folder is read as <folder>/<folder>.xml; one without it names the file looked for."""
    folder = tmp_path / "rlv"
    folder.mkdir()
    with pytest.raises(InputError, match=re.escape(str(folder / "rlv.xml"))):
        load_vehicle(folder)
    shutil.copy(default_vehicle_path(), folder / "rlv.xml")
    assert load_vehicle(folder).mass_slug > 0.0


# Commands and output paths -----------------------------------------------------------------

def test_fly_stopped_by_an_input_check_leaves_no_output_folder(tmp_path, tiny_envelope, monkeypatch, capsys):
    """A scenario that loads but fails a check of the flight itself (no initial state with
    envelope margin 1 in one draw) is an error before anything is written."""
    monkeypatch.setenv("GLIDEBACK_CACHE", str(tmp_path / "cache"))
    path = tmp_path / "nostart.toml"
    path.write_text(TINY + "[initial]\ndistribution = \"inside\"\nmargin = 1.0\nmax_draws = 1\n"
                    "min_altitude_ft = 500\nmax_altitude_ft = 1000\nmin_x_ft = -5000\nmax_x_ft = -3000\n"
                    "[campaign]\nruns = 1\n")
    out = tmp_path / "out"
    assert main(["fly", str(path), "--run", "0", "--out", str(out)]) == 2
    assert "max_draws" in capsys.readouterr().err and not out.exists()


@pytest.mark.parametrize("name", ["../../etc", "/tmp/elsewhere", "a/b", "..", ".", "runs\\\\x", "", "x..y"])
def test_scenario_names_cannot_leave_the_output_folder(tmp_path, monkeypatch, capsys, name):
    """`name` (or, without it, the file name) names the default output folder runs/<name>:
    anything but one plain folder name is refused before any command writes."""
    monkeypatch.chdir(tmp_path)
    path = tmp_path / ("..toml" if name == "" else "s.toml")
    path.write_text(f'name = "{name}"\n' + TINY.split("\n", 1)[1])
    with pytest.raises(InputError, match=re.escape(str(path))):
        scenario.load(path)
    for command in (["fly", str(path), "--run", "0"], ["envelope", str(path)], ["campaign", str(path)]):
        assert main(command) == 2 and "plain folder name" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]


def test_plain_scenario_names_and_file_names_are_kept(tmp_path):
    for name in ("quickstart", "gusty-2.5_b+c"):
        (tmp_path / "s.toml").write_text(f'name = "{name}"\n')
        assert scenario.load(tmp_path / "s.toml").name == name
    (tmp_path / "from-file.toml").write_text("")
    assert scenario.load(tmp_path / "from-file.toml").name == "from-file"
