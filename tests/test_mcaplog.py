"""FlightRecord and the MCAP log: channels, schemas, decimation, sim-clock times, metadata,
zstd chunks, events, and what an interrupted or killed writer leaves behind. Synthetic
flights (a straight descent to a touchdown), no JSBSim."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader

from testbed.mcaplog import INTERRUPTED_METADATA_NAME, METADATA_NAME, McapRunWriter, write_mcap
from testbed.record import FlightRecord, sim_time_ns
from testbed.units import FPS_PER_KT

ROW_TOPICS = ("/state", "/command", "/wind", "/envelope")
JSON_TYPES = {"number": (int, float), "boolean": (bool,), "string": (str,), "object": (dict,)}
META = {"scenario": "straight-in", "seed": 11, "run_index": 4, "code_version": "0.1.0+abc", "vehicle_sha256": "ab" * 32}


def descent(n=301, dt=1.0 / 30.0, record=None):
    """A straight descent at 400 ft/s and -8 deg to h = 0 at the last row; no envelope for
    the first 5 rows (margin NaN), the safety controller intervening on rows 100..149."""
    rec = FlightRecord(META, capacity=64) if record is None else record  # small: append must grow it
    gamma = math.radians(-8.0)
    rec.event(0.0, "start")
    for i in range(n):
        t = i * dt
        h = 400.0 * math.sin(-gamma) * (n - 1 - i) * dt
        x = -400.0 * math.cos(gamma) * (n - 1 - i) * dt
        intervening = 100 <= i < 150
        if i in (100, 150):
            rec.event(t, "intervention_start" if intervening else "intervention_end", margin=0.01)
        rec.append(t, (h, x, 5.0, 400.0, gamma, 0.01), 0.12, 0.0 if not intervening else 0.3, 0.11, 0.02,
                   (-10.0, 4.0), math.nan if i < 5 else 0.5 - i / n, i >= 5, intervening)
    rec.event((n - 1) * dt, "touchdown", sink_rate_fps=9.2, x_ft=-3.0, first_contact="main")
    return rec


def read(path):
    """(summary, [(topic, log_time, publish_time, sequence, decoded JSON)] in file order,
    metadata {name: dict})."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = [(ch.topic, m.log_time, m.publish_time, m.sequence, json.loads(m.data))
                    for _s, ch, m in reader.iter_messages(log_time_order=False)]
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    return summary, messages, metadata


def test_flight_record_grows_freezes_and_checks_events():
    rec = descent(n=200)
    assert len(rec) == 200 and rec.state.shape == (200, 6) and rec.t[-1] == pytest.approx(199 / 30)
    assert not rec.state.flags.writeable
    data = rec.finish()
    assert len(data) == 200 and not data.margin.flags.writeable and data.intervening.sum() == 50
    np.testing.assert_array_equal(data.t, np.arange(200) * (1.0 / 30.0))
    assert [e.kind for e in data.events] == ["start", "intervention_start", "intervention_end", "touchdown"]
    assert data.metadata["seed"] == 11
    with pytest.raises(RuntimeError):
        rec.append(10.0, np.zeros(6), 0, 0, 0, 0, (0, 0))
    fresh = FlightRecord()
    with pytest.raises(ValueError):
        fresh.event(0.0, "landed")
    with pytest.raises(ValueError):
        fresh.event(0.0, "failure", reason=object())
    with pytest.raises(ValueError):
        fresh.event(0.0, "failure", value=math.nan)
    fresh.event(2.0, "start")
    with pytest.raises(ValueError):
        fresh.event(1.0, "failure")


def test_mcap_reads_back_decimated_with_schemas_times_metadata_and_zstd(tmp_path):
    rec = descent().finish()
    path = tmp_path / "run.mcap"
    write_mcap(path, rec, every=3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mcap"]
    summary, messages, metadata = read(path)

    channels = {c.topic: c for c in summary.channels.values()}
    assert set(channels) == {*ROW_TOPICS, "/events"}
    schemas = {}
    for topic, ch in channels.items():
        assert ch.message_encoding == "json"
        schema = summary.schemas[ch.schema_id]
        assert schema.encoding == "jsonschema"
        schemas[topic] = json.loads(schema.data)
        assert schemas[topic]["type"] == "object" and "t" in schemas[topic]["properties"]
    rows = np.arange(0, 301, 3)
    counts = {channels[t].id: len(rows) for t in ROW_TOPICS} | {channels["/events"].id: 4}
    assert dict(summary.statistics.channel_message_counts) == counts
    assert summary.chunk_indexes and {c.compression for c in summary.chunk_indexes} == {"zstd"}

    log_times = [m[1] for m in messages]
    assert all(a <= b for a, b in zip(log_times, log_times[1:]))
    for topic, log_time, publish_time, _seq, msg in messages:
        assert log_time == publish_time == int(sim_time_ns(msg["t"]))
        props = schemas[topic]["properties"]
        for key, value in msg.items():
            assert isinstance(value, JSON_TYPES[props[key]["type"]]), (topic, key, value)

    by_topic = {t: [m for m in messages if m[0] == t] for t in channels}
    state = [m[4] for m in by_topic["/state"]]
    assert [m[3] for m in by_topic["/state"]] == rows.tolist()  # sequence = step index
    np.testing.assert_array_equal([s["t"] for s in state], rec.t[rows])
    np.testing.assert_allclose([s["h_ft"] for s in state], rec.state[rows, 0])
    np.testing.assert_allclose([s["V_kt"] for s in state], 400.0 / FPS_PER_KT)
    np.testing.assert_allclose([s["gamma_deg"] for s in state], -8.0)
    command = [m[4] for m in by_topic["/command"]]
    assert sum(c["intervening"] for c in command) == np.count_nonzero(rec.intervening[rows])
    assert command[40]["bank_cmd_deg"] == pytest.approx(math.degrees(0.3))  # row 120
    envelope = [m[4] for m in by_topic["/envelope"]]
    assert "margin" not in envelope[1] and envelope[1]["inside"] is False  # row 3: no envelope, no NaN
    assert envelope[2]["margin"] == pytest.approx(0.5 - 6 / 301) and envelope[2]["inside"] is True
    assert by_topic["/wind"][0][4] == {"t": 0.0, "wx_fps": -10.0, "wy_fps": 4.0}

    events = [m[4] for m in by_topic["/events"]]
    assert [e["kind"] for e in events] == ["start", "intervention_start", "intervention_end", "touchdown"]
    assert messages[-1][0] == "/events" and events[-1]["detail"]["sink_rate_fps"] == 9.2
    assert events[-1]["t"] == pytest.approx(10.0)

    assert set(metadata) == {METADATA_NAME}
    assert all(isinstance(v, str) for v in metadata[METADATA_NAME].values())
    assert {k: json.loads(v) if k in ("seed", "run_index") else v for k, v in metadata[METADATA_NAME].items()} == META


def test_streaming_updates_write_the_same_messages_as_one_write(tmp_path):
    whole = descent().finish()
    write_mcap(tmp_path / "whole.mcap", whole, every=4)
    live = FlightRecord(META)
    with McapRunWriter(tmp_path / "live.mcap", live, every=4) as writer:
        for i in range(len(whole)):
            for e in whole.events[:-1]:
                if e.t == whole.t[i]:
                    live.event(e.t, e.kind, **e.detail)
            live.append(whole.t[i], whole.state[i], whole.alpha_cmd[i], whole.bank_cmd[i], whole.alpha[i],
                        whole.bank[i], whole.wind[i], whole.margin[i], whole.inside[i], whole.intervening[i])
            if i % 7 == 6:  # an update cadence unrelated to the decimation
                writer.update()
        live.event(whole.events[-1].t, "touchdown", **whole.events[-1].detail)
    _s, streamed, _m = read(tmp_path / "live.mcap")
    _s, written, _m = read(tmp_path / "whole.mcap")
    assert len([m for m in streamed if m[0] == "/state"]) == math.ceil(301 / 4)
    assert streamed == written


def test_interrupted_writer_leaves_a_finalized_file_under_an_interrupted_name(tmp_path):
    path = tmp_path / "run.mcap"
    path.write_bytes(b"an old, complete run")  # replaced: it must not survive a failed run
    rec = FlightRecord(META)
    with pytest.raises(RuntimeError, match="JSBSim stopped"):
        with McapRunWriter(path, rec, every=2) as writer:
            descent(n=120, record=rec)
            writer.update()
            rec.append(4.0, (10.0, -70.0, 5.0, 400.0, -0.1, 0.0), 0.1, 0.0, 0.1, 0.0, (0.0, 0.0))
            rec.append(4.1, (9.0, -60.0, 5.0, 400.0, -0.1, 0.0), 0.1, 0.0, 0.1, 0.0, (0.0, 0.0))
            raise RuntimeError("JSBSim stopped the simulation")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.interrupted.mcap"]
    summary, messages, metadata = read(tmp_path / "run.interrupted.mcap")
    state_t = [m[4]["t"] for m in messages if m[0] == "/state"]
    # rows 0, 2, ..., 120 (the last update included) and the last, 121: the state before the error
    assert len(state_t) == 62 and state_t[-2:] == [4.0, 4.1]
    assert summary.statistics.message_count == len(messages)
    assert metadata[INTERRUPTED_METADATA_NAME]["error"] == "RuntimeError: JSBSim stopped the simulation"
    assert json.loads(metadata[METADATA_NAME]["run_index"]) == 4


class _Stopped(BaseException):
    """Stands for the Terminated a worker's SIGTERM raises wherever the run happens to be."""


def test_a_writer_stopped_while_it_opens_leaves_no_file(tmp_path, monkeypatch):
    """A SIGTERM between opening the .part and writing its header (a clean-clone CI run
    caught an empty run-3.mcap.part): no file, rather than one no reader can open."""
    import testbed.mcaplog as mcaplog
    opened = mcaplog.json_schema

    def schema_then_stop(topic):
        if topic == "/wind":
            raise _Stopped
        return opened(topic)
    monkeypatch.setattr(mcaplog, "json_schema", schema_then_stop)
    path = tmp_path / "run.mcap"
    path.write_bytes(b"an old, complete run")  # replaced, as by any new run
    with pytest.raises(_Stopped):
        McapRunWriter(path, FlightRecord(META))
    assert list(tmp_path.iterdir()) == []


def test_two_attempts_of_one_run_write_their_own_part_files(tmp_path):
    """Two attempts of one run at once (a Dask task cancelled while flying, beside its
    resubmission), each with its own part tag: neither truncates the other's file, both
    close, and the file under the final name is complete and readable. With one shared
    run.mcap.part the second attempt's open truncated the first's, and whichever closed
    second found no .part to rename (a clean-clone CI run)."""
    path = tmp_path / "run.mcap"
    first = McapRunWriter(path, descent(), part_tag="a1")
    second = McapRunWriter(path, descent(), part_tag="b2")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mcap.a1.part", "run.mcap.b2.part"]
    first.close()
    second.close()
    assert [p.name for p in tmp_path.iterdir()] == ["run.mcap"]
    assert len(read(path)[1]) > 0


def test_killed_writer_leaves_only_a_part_file_with_the_finished_chunks(tmp_path):
    path = tmp_path / "run.mcap"
    script = (f"import os, sys; sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
              "from test_mcaplog import descent\n"
              "from testbed.mcaplog import McapRunWriter\n"
              f"w = McapRunWriter({str(path)!r}, descent(), chunk_size=16 * 1024)\n"
              "w.update()\n"
              "os._exit(3)\n")  # killed: no close, no Python cleanup
    done = subprocess.run([sys.executable, "-c", script], cwd=Path(__file__).parent.parent, capture_output=True, text=True)
    assert done.returncode == 3, done.stderr
    part = tmp_path / "run.mcap.part"
    assert sorted(p.name for p in tmp_path.iterdir()) == [part.name]
    with open(part, "rb") as f:
        with pytest.raises(McapError):  # no footer, no summary: not a finished MCAP
            list(make_reader(f).iter_messages())
    salvaged = []
    with open(part, "rb") as f:
        with pytest.raises(EndOfFile):
            for record in StreamReader(f).records:
                if isinstance(record, Message) and record.channel_id == 1:  # /state, registered first
                    salvaged.append(record.sequence)
    assert 0 < len(salvaged) < 301 and salvaged == list(range(len(salvaged)))  # all but the last chunk


def test_a_decimated_log_keeps_the_final_sample_and_a_streamed_one_writes_it_once(tmp_path):
    """Rows 0, every, 2 every, ... and always the last: the touchdown's state, whatever its
    index (before stop 33, 2 runs in 3 of careless-pilot.toml's every_steps = 3 lost it)."""
    rec = descent().finish()  # 301 rows: the last, 300, is no multiple of 7
    write_mcap(tmp_path / "whole.mcap", rec, every=7)
    _s, messages, _m = read(tmp_path / "whole.mcap")
    sequences = [m[3] for m in messages if m[0] == "/state"]
    assert sequences == list(range(0, 295, 7)) + [300]
    live = FlightRecord(META)
    with McapRunWriter(tmp_path / "live.mcap", live, every=7) as writer:
        for i in range(len(rec)):  # as the flight loop streams it: updates now and then, the last row after them
            for e in rec.events[:-1]:
                if e.t == rec.t[i]:
                    live.event(e.t, e.kind, **e.detail)
            live.append(rec.t[i], rec.state[i], rec.alpha_cmd[i], rec.bank_cmd[i], rec.alpha[i], rec.bank[i],
                        rec.wind[i], rec.margin[i], rec.inside[i], rec.intervening[i])
            if i % 50 == 49:
                writer.update()
        live.event(rec.events[-1].t, "touchdown", **rec.events[-1].detail)
    _s, streamed, _m = read(tmp_path / "live.mcap")
    assert [m[3] for m in streamed if m[0] == "/state"] == sequences
    assert messages[-1][0] == "/events" and [m[4]["h_ft"] for m in messages if m[0] == "/state"][-1] == rec.state[300, 0]
