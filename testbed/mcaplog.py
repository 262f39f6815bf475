"""MCAP log of one flight, for Foxglove and the `mcap` reader.

Channels (JSON messages, one JSON Schema each, schema encoding "jsonschema"):
    /state     t, h_ft, x_ft, y_ft, V_fps, V_kt, gamma_deg, psi_deg
    /command   t, alpha_cmd_deg, bank_cmd_deg, alpha_deg, bank_deg, intervening
    /wind      t, wx_fps, wy_fps
    /envelope  t, margin, inside
    /events    t, kind, detail
Fields are flat numbers and booleans, so Foxglove plots them directly (`/state.h_ft`).
Angles are in degrees and speed is also in knots in the messages only, for people reading
plots; the code keeps rad and ft/s. JSON has no NaN: a non-finite value is left out of its
message (margin without an envelope), which Foxglove plots as a gap. The row topics'
messages are encoded by orjson (a few us per row, where the json module took about 25),
the few events by the json module, which refuses a NaN (allow_nan=False) where orjson
would write null. log_time and publish_time are the simulation time in ns. Chunks are
zstd-compressed. One metadata record, "glideback", holds the record's metadata (values as
strings, JSON for non-strings).

Files: the writer writes `<path>.part` (`<path>.<tag>.part` given a part_tag: a Dask
attempt's, since a cancelled task may still be running beside its resubmission) and
renames it on close, so a file under the final name is always complete. If the `with` block raises, the writer still writes the rows
recorded so far, adds a metadata record "glideback.interrupted" with the error, finalizes
the file (valid, indexed) and names it `<stem>.interrupted.mcap`. A process killed
outright leaves only the truncated `<path>.part`: every update flushes the finished
chunks (about `chunk_size` bytes each) to it, so `glideback recover` (testbed.recover)
salvages all but the chunk in progress.
"""

import contextlib
import json
import math
import os
import struct
import zlib
from pathlib import Path

import numpy as np
import orjson
import zstandard

from testbed.record import EVENT_KINDS, decimated_rows, sim_time_ns
from testbed.units import DEG_PER_RAD, FPS_PER_KT

_dumps = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode

METADATA_NAME = "glideback"
INTERRUPTED_METADATA_NAME = "glideback.interrupted"

_FIELDS = {
    "/state": ("glideback.State", "Vehicle state in the runway frame (origin at the threshold, x along the centreline in the landing direction, y right); angles in degrees for plotting", {
        "h_ft": ("number", "height of the lowest main-gear contact above the runway, ft"),
        "x_ft": ("number", "along the centreline from the threshold, landing direction, ft"),
        "y_ft": ("number", "cross-track, positive right of the centreline, ft"),
        "V_fps": ("number", "airspeed, ft/s"),
        "V_kt": ("number", "airspeed, kt"),
        "gamma_deg": ("number", "air-path angle, positive up, deg"),
        "psi_deg": ("number", "heading of the air-relative velocity from the runway axis, positive right, deg"),
    }),
    "/command": ("glideback.Command", "Commanded and actual angle of attack and wind-axis bank, deg", {
        "alpha_cmd_deg": ("number", "commanded angle of attack, deg"),
        "bank_cmd_deg": ("number", "commanded wind-axis bank, positive right, deg"),
        "alpha_deg": ("number", "angle of attack, deg"),
        "bank_deg": ("number", "wind-axis bank, positive right, deg"),
        "intervening": ("boolean", "the safety controller overrode the nominal guidance"),
    }),
    "/wind": ("glideback.Wind", "Wind in the runway frame, the direction the air moves towards", {
        "wx_fps": ("number", "along the runway, negative is a headwind, ft/s"),
        "wy_fps": ("number", "cross-runway, positive towards the right, ft/s"),
    }),
    "/envelope": ("glideback.Envelope", "Safe-envelope membership", {
        "margin": ("number", "envelope value at the state, dimensionless, positive inside; absent without an envelope"),
        "inside": ("boolean", "the state is inside the envelope"),
    }),
    "/events": ("glideback.Event", "A flight event", {
        "kind": ("string", "one of " + ", ".join(sorted(EVENT_KINDS))),
        "detail": ("object", "the event's figures (e.g. touchdown sink rate, failure reason)"),
    }),
}


ROW_TOPICS = ("/state", "/command", "/wind", "/envelope")


def _event_json(event):
    return _dumps({"t": event.t, "kind": event.kind, "detail": event.detail}).encode()


def json_schema(topic):
    """The JSON Schema (a dict) of a topic's messages."""
    title, description, fields = _FIELDS[topic]
    properties = {"t": {"type": "number", "description": "simulation time, s"}}
    properties.update({name: {"type": kind, "description": text} for name, (kind, text) in fields.items()})
    if topic == "/events":
        properties["kind"]["enum"] = sorted(EVENT_KINDS)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title,
            "description": description, "type": "object", "properties": properties,
            "required": ["t", "kind"] if topic == "/events" else ["t"]}


class McapRunWriter:
    """Streams a FlightRecord to an MCAP file while the loop records it.

    `record` is the live FlightRecord (its metadata goes into the file at open); each
    `update()` writes the rows and events recorded since the last one; rows are
    decimated to every `every`-th step (row indices 0, every, 2 every, ..., and at the
    close the last, the final sample: record.decimated_rows), events are all written. Messages are compressed in chunks of about `chunk_size` bytes, and a
    process killed outright loses the chunk in progress. Use as a context manager; an
    existing file at `path` is replaced. part_tag: the file is written as
    `<path>.<part_tag>.part` until it is renamed (module docstring), else `<path>.part`."""

    def __init__(self, path, record, every=1, chunk_size=64 * 1024, part_tag=""):
        if int(every) != every or every < 1:
            raise ValueError(f"every must be a positive integer, got {every!r}")
        self.path = Path(path)
        self.part_path = self.path.with_name(self.path.name + (f".{part_tag}" if part_tag else "") + ".part")
        self.interrupted_path = self.path.with_name(f"{self.path.stem}.interrupted{self.path.suffix}")
        self.record, self.every = record, int(every)
        self._next_row, self._next_event = 0, 0
        for stale in (self.path, self.interrupted_path):
            stale.unlink(missing_ok=True)
        self._stream = None
        try:
            self._stream = open(self.part_path, "wb")
            self._writer = _Writer(self._stream, chunk_size)
            self._channels = {}
            for topic in _FIELDS:
                schema = json_schema(topic)
                schema_id = self._writer.register_schema(schema["title"], "jsonschema", json.dumps(schema).encode())
                self._channels[topic] = self._writer.register_channel(topic, "json", schema_id)
            self._writer.add_metadata(METADATA_NAME, _strings(record.metadata))
        except BaseException:  # e.g. a worker's SIGTERM: a log not begun leaves no file, not an empty .part
            if self._stream is not None:
                self._stream.close()
            self.part_path.unlink(missing_ok=True)
            raise

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(error=exc)
        return False

    def update(self, final=False):
        """Write the rows (every `every`-th) and events recorded since the last update, in
        time order; final (the close's): also the last row, the final sample, whatever its
        index (record.decimated_rows). Events must not predate rows already written by an
        earlier update."""
        if self._stream.closed:
            raise RuntimeError(f"{self.path}: McapRunWriter.update after close")
        rec = self.record
        rows = decimated_rows(len(rec), self.every, self._next_row, last=final)
        events = rec.events[self._next_event:]
        t, event_t = rec.t[rows], np.array([e.t for e in events], dtype=float)
        if not (np.all(np.isfinite(t)) and np.all(t >= 0.0) and np.all(event_t >= 0.0)):
            raise ValueError("MCAP log times must be finite simulation times >= 0 s")
        # One batch in file order: per row its four messages (sequence: the row index),
        # each event (sequence: its index) before the first row later than it.
        per_row = len(ROW_TOPICS)
        datas = self._row_messages(rows)
        channels = np.tile([self._channels[topic] for topic in ROW_TOPICS], len(rows))
        times, sequences = np.repeat(sim_time_ns(t), per_row), np.repeat(rows, per_row)
        at = per_row * np.searchsorted(t, event_t, side="right")
        channels = np.insert(channels, at, self._channels["/events"])
        times = np.insert(times, at, sim_time_ns(event_t))
        sequences = np.insert(sequences, at, self._next_event + np.arange(len(events)))
        for k in reversed(range(len(events))):  # from the last, so that earlier positions hold
            datas.insert(int(at[k]), _event_json(events[k]))
        self._writer.add_messages(channels, times, sequences, datas)
        if len(rows):
            self._next_row = int(rows[-1]) + self.every
        self._next_event += len(events)
        self._stream.flush()  # finished chunks reach the file, for a process killed later

    def _row_messages(self, rows):
        rec = self.record
        s = rec.state[rows]
        columns = {
            "/state": {"t": rec.t[rows], "h_ft": s[:, 0], "x_ft": s[:, 1], "y_ft": s[:, 2],
                       "V_fps": s[:, 3], "V_kt": s[:, 3] / FPS_PER_KT,
                       "gamma_deg": s[:, 4] * DEG_PER_RAD, "psi_deg": s[:, 5] * DEG_PER_RAD},
            "/command": {"t": rec.t[rows], "alpha_cmd_deg": rec.alpha_cmd[rows] * DEG_PER_RAD,
                         "bank_cmd_deg": rec.bank_cmd[rows] * DEG_PER_RAD,
                         "alpha_deg": rec.alpha[rows] * DEG_PER_RAD, "bank_deg": rec.bank[rows] * DEG_PER_RAD,
                         "intervening": rec.intervening[rows]},
            "/wind": {"t": rec.t[rows], "wx_fps": rec.wind[rows, 0], "wy_fps": rec.wind[rows, 1]},
            "/envelope": {"t": rec.t[rows], "margin": rec.margin[rows], "inside": rec.inside[rows]},
        }
        messages = [None] * (len(ROW_TOPICS) * len(rows))  # the rows' messages in file order
        for i, topic in enumerate(ROW_TOPICS):
            messages[i::len(ROW_TOPICS)] = _encode(columns[topic])
        return messages

    def close(self, error=None):
        """Write what is left and finalize the file: under `path` if error is None, else
        (an exception or its text) under `interrupted_path` with the error in a metadata
        record. A second call does nothing."""
        if self._stream.closed:
            return
        try:
            if error is None:
                self.update(final=True)
            else:
                with contextlib.suppress(ValueError):  # rows with bad times stay out
                    self.update(final=True)
                self._writer.add_metadata(INTERRUPTED_METADATA_NAME, {"error": _describe(error)})
            self._writer.finish()
        finally:
            self._stream.close()
        os.replace(self.part_path, self.path if error is None else self.interrupted_path)


def write_mcap(path, record, every=1):
    """Write a whole FlightRecord (or FlightData) to the MCAP file `path`, rows decimated
    to every `every`-th step."""
    with McapRunWriter(path, record, every):
        pass  # the close writes every row, its final update the last


def _encode(columns):
    """JSON bytes per row of a dict of equal-length columns (numbers or booleans). orjson
    writes each column at once (floats in their shortest round-trip form, as repr; true,
    false), and each row fills a template with its values; a row with a non-finite number
    is written from a dict without it (orjson would write it as null)."""
    names, arrays = tuple(columns), [np.asarray(c) for c in columns.values()]
    if not len(arrays[0]):
        return []
    template = ("{" + ",".join(f'"{name}":%s' for name in names) + "}").encode()
    out = [template % row for row in zip(*(orjson.dumps(a.tolist())[1:-1].split(b",") for a in arrays))]
    finite = np.logical_and.reduce([np.isfinite(a) for a in arrays if a.dtype != bool])
    for i in np.flatnonzero(~finite).tolist():
        row = zip(names, (a[i].item() for a in arrays))
        out[i] = orjson.dumps({k: v for k, v in row if isinstance(v, bool) or math.isfinite(v)})
    return out


def _strings(metadata):
    """MCAP metadata values must be strings: strings as they are, the rest as JSON."""
    return {str(k): v if isinstance(v, str) else json.dumps(v) for k, v in metadata.items()}


def _describe(error):
    """An error's text: a string as it is, an exception as 'Type: message'."""
    if isinstance(error, str):
        return error
    return f"{type(error).__name__}: {error}" if str(error) else type(error).__name__


# The MCAP container (https://mcap.dev/spec), written here rather than with mcap.writer,
# whose per-message cost (about 30 us) would be most of a closed-loop step. Records are
# opcode (u8), content length (u64), content; little-endian. Schemas, channels and
# metadata go in the data section outside chunks; messages in zstd chunks, each followed
# by its message indexes; the summary repeats schemas and channels and adds statistics,
# chunk and metadata indexes, and offsets to each group. CRCs are zlib's CRC-32, as MCAP's.

MAGIC = b"\x89MCAP0\r\n"
_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK, _MESSAGE_INDEX, _CHUNK_INDEX = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08
_STATISTICS, _METADATA, _METADATA_INDEX, _SUMMARY_OFFSET, _DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F
# A Message record's fields before its data, packed (31 bytes).
_MESSAGE_HEAD = np.dtype([("opcode", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                          ("log_time", "<u8"), ("publish_time", "<u8")])


def _string(text):
    data = text.encode()
    return struct.pack("<I", len(data)) + data


def _string_map(mapping):
    body = b"".join(_string(k) + _string(v) for k, v in mapping.items())
    return struct.pack("<I", len(body)) + body


def _record(opcode, content):
    return struct.pack("<BQ", opcode, len(content)) + content


class _Writer:
    """A chunked, zstd-compressed MCAP writer with the summary and indexes readers seek by."""

    def __init__(self, stream, chunk_size):
        self._stream, self._chunk_size = stream, int(chunk_size)
        self._pos, self._crc = 0, 0
        self._schemas, self._channels, self._chunk_indexes, self._metadata_indexes = [], [], [], []
        self._counts, self._count, self._start, self._end = {}, 0, 0, 0
        self._compressor = zstandard.ZstdCompressor(level=1)  # on these JSON rows: faster than the default 3, and smaller
        self._new_chunk()
        self._write(MAGIC + _record(_HEADER, _string("") + _string("glideback")))

    def _write(self, data):
        self._stream.write(data)
        self._pos += len(data)
        self._crc = zlib.crc32(data, self._crc)

    def _new_chunk(self):
        # the chunk's records, and per batch added to it: (channel ids, log times, offsets in the chunk)
        self._chunk, self._index = bytearray(), []

    def register_schema(self, name, encoding, data):
        record = _record(_SCHEMA, struct.pack("<H", len(self._schemas) + 1) + _string(name) + _string(encoding)
                         + struct.pack("<I", len(data)) + data)
        self._schemas.append(record)
        self._write(record)
        return len(self._schemas)

    def register_channel(self, topic, message_encoding, schema_id):
        channel_id = len(self._channels) + 1
        record = _record(_CHANNEL, struct.pack("<HH", channel_id, schema_id) + _string(topic)
                         + _string(message_encoding) + _string_map({}))
        self._channels.append(record)
        self._counts[channel_id] = 0
        self._write(record)
        return channel_id

    def add_metadata(self, name, metadata):
        record = _record(_METADATA, _string(name) + _string_map(metadata))
        self._metadata_indexes.append(_record(_METADATA_INDEX, struct.pack("<QQ", self._pos, len(record)) + _string(name)))
        self._write(record)

    def add_messages(self, channels, times, sequences, datas):
        """Append messages (equal-length: integer arrays of channel ids, log time = publish
        time in ns and sequences, a list of data bytes), in file order, to the chunk; the
        chunk is written as soon as it holds chunk_size bytes or more."""
        n = len(datas)
        head = np.empty(n, _MESSAGE_HEAD)
        lengths = np.fromiter(map(len, datas), np.int64, n)
        head["opcode"], head["length"], head["channel"] = _MESSAGE, _MESSAGE_HEAD.itemsize - 9 + lengths, channels
        head["sequence"], head["log_time"], head["publish_time"] = sequences, times, times
        heads, size = head.tobytes(), _MESSAGE_HEAD.itemsize
        ends = np.cumsum(size + lengths)  # each record's end in the batch, bytes
        first = 0
        while first < n:
            done = int(ends[first - 1]) if first else 0
            # the records up to the first that ends chunk_size bytes or more into the chunk
            stop = min(int(np.searchsorted(ends, done + self._chunk_size - len(self._chunk))), n - 1) + 1
            starts = ends[first:stop] - (size + lengths[first:stop]) - done + len(self._chunk)
            self._index.append((channels[first:stop], times[first:stop], starts))
            self._chunk += b"".join([part for i in range(first, stop) for part in (heads[i * size:(i + 1) * size], datas[i])])
            if len(self._chunk) >= self._chunk_size:
                self._finish_chunk()
            first = stop

    def _finish_chunk(self):
        if not self._chunk:
            return
        records = bytes(self._chunk)
        compressed = self._compressor.compress(records)
        channels, times, starts = (np.concatenate(parts) for parts in zip(*self._index))
        start, end = int(times.min()), int(times.max())
        offset = self._pos
        self._write(_record(_CHUNK, struct.pack("<QQQI", start, end, len(records), zlib.crc32(records))
                            + _string("zstd") + struct.pack("<Q", len(compressed)) + compressed))
        length, index_start, index_offsets = self._pos - offset, self._pos, {}
        for channel_id in np.unique(channels).tolist():
            mine = channels == channel_id
            self._counts[channel_id] += int(np.count_nonzero(mine))
            flat = np.column_stack([times[mine], starts[mine]]).astype("<u8").tobytes()  # (log time, offset) pairs
            index_offsets[channel_id] = self._pos
            self._write(_record(_MESSAGE_INDEX, struct.pack("<HI", channel_id, len(flat)) + flat))
        offsets = b"".join(struct.pack("<HQ", c, o) for c, o in index_offsets.items())
        self._chunk_indexes.append(_record(_CHUNK_INDEX, struct.pack("<QQQQ", start, end, offset, length)
                                           + struct.pack("<I", len(offsets)) + offsets
                                           + struct.pack("<Q", self._pos - index_start) + _string("zstd")
                                           + struct.pack("<QQ", len(compressed), len(records))))
        self._start = start if self._count == 0 else min(self._start, start)
        self._end = max(self._end, end)
        self._count += len(channels)
        self._new_chunk()

    def finish(self):
        """Write the last chunk, the data end, the summary and the footer."""
        self._finish_chunk()
        self._write(_record(_DATA_END, struct.pack("<I", self._crc)))
        summary_start = self._pos
        self._crc = 0  # from here on: the summary's CRC
        counts = b"".join(struct.pack("<HQ", c, n) for c, n in self._counts.items())
        statistics = _record(_STATISTICS, struct.pack("<QHIIIIQQ", self._count, len(self._schemas), len(self._channels), 0,
                                                      len(self._metadata_indexes), len(self._chunk_indexes), self._start, self._end)
                             + struct.pack("<I", len(counts)) + counts)
        groups = []
        for opcode, records in ((_SCHEMA, self._schemas), (_CHANNEL, self._channels), (_STATISTICS, [statistics]),
                                (_CHUNK_INDEX, self._chunk_indexes), (_METADATA_INDEX, self._metadata_indexes)):
            if records:
                start = self._pos
                self._write(b"".join(records))
                groups.append(struct.pack("<BQQ", opcode, start, self._pos - start))
        offset_start = self._pos
        self._write(b"".join(_record(_SUMMARY_OFFSET, g) for g in groups))
        self._write(struct.pack("<BQQQ", _FOOTER, 20, summary_start, offset_start))
        self._stream.write(struct.pack("<I", self._crc) + MAGIC)
