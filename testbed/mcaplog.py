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
message (margin without an envelope), which Foxglove plots as a gap. log_time and
publish_time are the simulation time in ns. Chunks are zstd-compressed. One metadata
record, "glideback", holds the record's metadata (values as strings, JSON for non-strings).

Files: the writer writes `<path>.part` and renames it on close, so a file under the final
name is always complete. If the `with` block raises, the writer still writes the rows
recorded so far, adds a metadata record "glideback.interrupted" with the error, finalizes
the file (valid, indexed) and names it `<stem>.interrupted.mcap`. A process killed
outright leaves only the truncated `<path>.part`: every update flushes the finished
chunks (about `chunk_size` bytes each) to it, so `mcap recover` salvages all but the chunk
in progress.
"""

import contextlib
import json
import math
import os
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from testbed.record import EVENT_KINDS, sim_time_ns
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
    decimated to every `every`-th step (row indices 0, every, 2 every, ...), events are
    all written. Messages are compressed in chunks of about `chunk_size` bytes, and a
    process killed outright loses the chunk in progress. Use as a context manager; an
    existing file at `path` is replaced."""

    def __init__(self, path, record, every=1, chunk_size=64 * 1024):
        if int(every) != every or every < 1:
            raise ValueError(f"every must be a positive integer, got {every!r}")
        self.path = Path(path)
        self.part_path = self.path.with_name(self.path.name + ".part")
        self.interrupted_path = self.path.with_name(f"{self.path.stem}.interrupted{self.path.suffix}")
        self.record, self.every = record, int(every)
        self._next_row, self._next_event = 0, 0
        for stale in (self.path, self.interrupted_path):
            stale.unlink(missing_ok=True)
        self._stream = open(self.part_path, "wb")
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start()
        self._channels = {}
        for topic in _FIELDS:
            schema = json_schema(topic)
            schema_id = self._writer.register_schema(schema["title"], "jsonschema", json.dumps(schema).encode())
            self._channels[topic] = self._writer.register_channel(topic, "json", schema_id)
        self._writer.add_metadata(METADATA_NAME, _strings(record.metadata))

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close(error=exc)
        return False

    def update(self):
        """Write the rows (every `every`-th) and events recorded since the last update, in
        time order. Events must not predate rows already written by an earlier update."""
        if self._stream.closed:
            raise RuntimeError(f"{self.path}: McapRunWriter.update after close")
        rec = self.record
        rows = np.arange(self._next_row, len(rec), self.every)
        events = rec.events[self._next_event:]
        t, event_t = rec.t[rows], np.array([e.t for e in events], dtype=float)
        if not (np.all(np.isfinite(t)) and np.all(t >= 0.0) and np.all(event_t >= 0.0)):
            raise ValueError("MCAP log times must be finite simulation times >= 0 s")
        ns, event_ns = sim_time_ns(t).tolist(), sim_time_ns(event_t).tolist()
        # Each event goes after the rows at or before its time.
        event_at = np.searchsorted(t, event_t, side="right").tolist() + [len(rows) + 1]
        k = 0
        for j, row in enumerate(self._row_messages(rows)):
            while event_at[k] <= j:
                self._event(events[k], event_ns[k], self._next_event + k)
                k += 1
            for topic, data in row:
                self._writer.add_message(self._channels[topic], ns[j], data, ns[j], int(rows[j]))
        for k in range(k, len(events)):
            self._event(events[k], event_ns[k], self._next_event + k)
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
        encoded = [[(topic, data) for data in _encode(cols)] for topic, cols in columns.items()]
        return list(zip(*encoded))

    def _event(self, event, ns, sequence):
        data = _dumps({"t": event.t, "kind": event.kind, "detail": event.detail}).encode()
        self._writer.add_message(self._channels["/events"], ns, data, ns, sequence)

    def close(self, error=None):
        """Write what is left and finalize the file: under `path` if error is None, else
        (an exception or its text) under `interrupted_path` with the error in a metadata
        record. A second call does nothing."""
        if self._stream.closed:
            return
        try:
            if error is None:
                self.update()
            else:
                with contextlib.suppress(ValueError):  # rows with bad times stay out
                    self.update()
                self._writer.add_metadata(INTERRUPTED_METADATA_NAME, {"error": _describe(error)})
            self._writer.finish()
        finally:
            self._stream.close()
        os.replace(self.part_path, self.path if error is None else self.interrupted_path)


def write_mcap(path, record, every=1):
    """Write a whole FlightRecord (or FlightData) to the MCAP file `path`, rows decimated
    to every `every`-th step."""
    with McapRunWriter(path, record, every) as writer:
        writer.update()


def _encode(columns):
    """JSON bytes per row of a dict of equal-length columns; non-finite numbers left out."""
    names = list(columns)
    out = []
    for values in zip(*(np.asarray(c).tolist() for c in columns.values())):
        msg = {k: v for k, v in zip(names, values) if v is True or v is False or math.isfinite(v)}
        out.append(_dumps(msg).encode())
    return out


def _strings(metadata):
    """MCAP metadata values must be strings: strings as they are, the rest as JSON."""
    return {str(k): v if isinstance(v, str) else json.dumps(v) for k, v in metadata.items()}


def _describe(error):
    """An error's text: a string as it is, an exception as 'Type: message'."""
    if isinstance(error, str):
        return error
    return f"{type(error).__name__}: {error}" if str(error) else type(error).__name__
