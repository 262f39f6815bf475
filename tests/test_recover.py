"""`glideback recover`: a run's MCAP log cut at many offsets (inside a chunk, between a chunk
and its indexes, in the header, in the summary), a killed writer's .part, flipped bytes,
and files that are not MCAP. The recovered file must read back with CRCs validated and hold
exactly the messages of the chunks that were whole before the damage, in order. What the
original held is read with the `mcap` package, not with testbed.recover."""

import io
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import breakup_chunk, make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader

from testbed.cli import main
from testbed.errors import InputError
from testbed.mcaplog import METADATA_NAME, McapRunWriter
from testbed.recover import RECOVERED_METADATA_NAME, default_out, recover

sys.path.insert(0, str(Path(__file__).parent))
from test_mcaplog import descent  # the synthetic flight of the MCAP tests

CHUNK_BYTES = 16 * 1024


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    """(bytes of a run's MCAP log with about a dozen chunks, its chunks as
    [(start offset, end offset, [(topic, log_time, sequence, data)])] in file order)."""
    path = tmp_path_factory.mktemp("orig") / "run.mcap"
    with McapRunWriter(path, descent(n=2000), chunk_size=CHUNK_BYTES) as writer:
        writer.update()
    data = path.read_bytes()
    summary = make_reader(io.BytesIO(data), validate_crcs=True).get_summary()
    topics = {c.id: c.topic for c in summary.channels.values()}
    index = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    records = [r for r in StreamReader(io.BytesIO(data), emit_chunks=True).records if isinstance(r, Chunk)]
    assert len(records) == len(index) >= 8
    chunks = [(ci.chunk_start_offset, ci.chunk_start_offset + ci.chunk_length,
               [(topics[m.channel_id], m.log_time, m.sequence, m.data) for m in breakup_chunk(r, validate_crc=True)
                if isinstance(m, Message)]) for ci, r in zip(index, records)]
    return data, chunks


def read_back(path):
    """(messages [(topic, log_time, sequence, data)] in file order, metadata {name: dict},
    schema names) of an MCAP file, every CRC checked."""
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        messages = [(ch.topic, m.log_time, m.sequence, m.data) for _s, ch, m in reader.iter_messages(log_time_order=False)]
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert summary.statistics.message_count == len(messages)
    return messages, metadata, sorted(s.name for s in summary.schemas.values())


def whole_before(chunks, cut):
    """The original messages of the chunks that end at or before byte `cut`."""
    return [m for start, end, msgs in chunks if end <= cut for m in msgs]


def cuts(chunks, size):
    """Offsets to cut at: inside the header and the schemas, before the first chunk, inside
    the first, a middle and the last chunk, right after a chunk (inside its message
    indexes), exactly at the next chunk, in the summary, and the whole file."""
    first, mid, last = chunks[0], chunks[len(chunks) // 2], chunks[-1]
    return [12, 300, first[0], first[0] + 9, (first[0] + first[1]) // 2, mid[0] + 100, mid[1] - 1, mid[1], mid[1] + 5,
            chunks[len(chunks) // 2 + 1][0], (last[0] + last[1]) // 2, last[1] + 40, size - 30, size]


def test_truncated_logs_recover_exactly_the_whole_chunks(original, tmp_path):
    data, chunks = original
    original_messages, original_meta, original_schemas = read_back(_write(tmp_path / "orig.mcap", data))
    for cut in cuts(chunks, len(data)):
        src = _write(tmp_path / f"cut-{cut}.mcap.part", data[:cut])
        result = recover(src)
        assert result.out == tmp_path / f"cut-{cut}.recovered.mcap"
        messages, meta, schemas = read_back(result.out)
        expected = original_messages if cut >= chunks[-1][1] else whole_before(chunks, cut)
        assert messages == expected, cut
        assert result.total == len(expected)
        assert result.messages == {t: sum(m[0] == t for m in expected) for t in result.messages}
        inside = [start for start, end, _m in chunks if start < cut < end]
        if inside:  # the damage begins where the cut chunk does
            assert result.damage_offset == inside[0] and "chunk" in result.damage
        if cut > 300:  # past the schemas, channels and the run's metadata
            assert schemas == original_schemas and meta[METADATA_NAME] == original_meta[METADATA_NAME]
            assert set(result.messages) == {"/state", "/command", "/wind", "/envelope", "/events"}
        assert meta[RECOVERED_METADATA_NAME]["messages"] == str(len(expected))
        assert (result.damage_offset is None) == (cut >= len(data) - 30)  # the data end survives a cut summary
        assert not list(tmp_path.glob("*.recovered.mcap.part"))


def test_a_flipped_byte_inside_a_chunk_drops_that_chunk_and_stops_there(original, tmp_path):
    data, chunks = original
    start, end, _msgs = chunks[3]
    damaged = bytearray(data)
    damaged[(start + end) // 2] ^= 0x40
    result = recover(_write(tmp_path / "flip.mcap", bytes(damaged)), tmp_path / "out.mcap")
    assert result.damage_offset == start and "chunk" in result.damage
    assert read_back(tmp_path / "out.mcap")[0] == whole_before(chunks, start)


def test_killed_writer_part_file_is_recovered_by_the_command(tmp_path, capsys):
    script = ("import sys; sys.path.insert(0, sys.argv[2]); import os\n"
              "from test_mcaplog import descent\n"
              "from testbed.mcaplog import McapRunWriter\n"
              "w = McapRunWriter(sys.argv[1], descent(n=1500), chunk_size=8192)\n"
              "w.update()\n"
              "os._exit(3)\n")  # killed: no close, no Python cleanup
    proc = subprocess.run([sys.executable, "-c", script, str(tmp_path / "run.mcap"), str(Path(__file__).parent)], check=False)
    assert proc.returncode == 3
    part = tmp_path / "run.mcap.part"
    assert main(["recover", str(part)]) == 0
    out = capsys.readouterr().out
    messages, meta, _schemas = read_back(tmp_path / "run.recovered.mcap")
    assert 0 < len(messages) < 4 * 1500 + 2 and meta[RECOVERED_METADATA_NAME]["source"] == str(part)
    assert f"recovered {len(messages)} messages" in out and "damage begins at byte" in out
    states = [m for m in messages if m[0] == "/state"]
    assert [m[2] for m in states] == list(range(len(states)))  # a prefix of the steps, none skipped


def test_files_that_are_not_mcap_are_input_errors_and_leave_no_output(tmp_path, capsys):
    for name, content in (("empty.mcap", b""), ("text.mcap", b"hello, not a log\n"), ("short.mcap", b"\x89MCA")):
        src = _write(tmp_path / name, content)
        with pytest.raises(InputError, match=name):
            recover(src)
        assert main(["recover", str(src)]) == 2 and name in capsys.readouterr().err
    with pytest.raises(InputError, match="missing.mcap"):
        recover(tmp_path / "missing.mcap")
    src = _write(tmp_path / "self.mcap", b"\x89MCAP0\r\n")
    with pytest.raises(InputError, match="itself"):
        recover(src, src)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.mcap", "self.mcap", "short.mcap", "text.mcap"]


def test_default_output_names():
    assert default_out("runs/run-3.mcap.part") == Path("runs/run-3.recovered.mcap")
    assert default_out("runs/run-3.mcap.0a1b2c3d4e5f.part") == Path("runs/run-3.recovered.mcap")  # a Dask attempt's
    assert default_out("a/run-3.interrupted.mcap") == Path("a/run-3.interrupted.recovered.mcap")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.floats(0.0, 1.0), flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(1, 255)), max_size=4))
def test_fuzzed_damage_recovers_a_prefix_or_is_an_input_error(original, tmp_path, cut, flips):
    data, chunks = original
    damaged = bytearray(data[:round(cut * len(data))])
    for where, mask in flips:
        if damaged:
            damaged[min(int(where * len(damaged)), len(damaged) - 1)] ^= mask
    src = _write(tmp_path / "fuzz.mcap", bytes(damaged))
    out = tmp_path / "fuzz.recovered.mcap"
    out.unlink(missing_ok=True)
    try:
        result = recover(src)
    except InputError as exc:
        assert str(src) in str(exc) and bytes(damaged[:8]) != data[:8]  # only a damaged magic is refused
        assert not out.exists()
        return
    messages = [m[1:] for m in read_back(out)[0]]
    every = [m[1:] for _s, _e, msgs in chunks for m in msgs]
    assert messages == every[:len(messages)] and result.total == len(messages)


def _write(path, data):
    path.write_bytes(data)
    return path
