"""A flight as the closed loop records it, one step at a time, for the loggers to write.

`FlightRecord` holds numpy columns preallocated and doubled when full, so appending a step
is a handful of array stores (about 1.5 us). The loggers (`testbed.mcaplog`,
`testbed.rerunlog`) read the filled rows of a live record or of the frozen `FlightData`
that `finish()` returns; both expose the same attribute names. Units: t in s of
simulation time (>= 0), state (h, x, y, V, gamma, psi) in ft, ft, ft, ft/s, rad, rad in
the runway frame, angles in rad, wind (W_x, W_y) in ft/s, margin dimensionless (NaN when
there is no envelope; `inside` is then False).
"""

import json
import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import NamedTuple

import numpy as np

EVENT_KINDS = frozenset({"start", "intervention_start", "intervention_end", "touchdown", "failure"})


class Event(NamedTuple):
    """Something that happened at sim time t (s): kind in EVENT_KINDS, detail a dict of
    JSON values (numbers, strings, booleans, None, lists, dicts)."""

    t: float
    kind: str
    detail: dict


def sim_time_ns(t):
    """Simulation times (s, array) as integer nanoseconds, rounded to the nearest ns."""
    return np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64)


def decimated_rows(n, every, start=0, last=True):
    """The row indices a log keeps of n rows at every `every`-th ([logging] every_steps):
    0, every, 2 every, ... and, with last, always the last (the final sample: the
    touchdown's or the failure's state); those from start on (a multiple of every: a
    streamed log's rows not yet written)."""
    rows = np.arange(start, n, every)
    if last and n and (n - 1) % every:
        rows = np.append(rows, n - 1)
    return rows


@dataclass(frozen=True)
class FlightData:
    """A finished flight: read-only columns of n rows (units as in the module docstring),
    events in time order and the metadata."""

    t: np.ndarray            # (n,) s
    state: np.ndarray        # (n, 6) h, x, y, V, gamma, psi
    alpha_cmd: np.ndarray    # (n,) rad
    bank_cmd: np.ndarray     # (n,) rad
    alpha: np.ndarray        # (n,) rad
    bank: np.ndarray         # (n,) rad
    wind: np.ndarray         # (n, 2) ft/s
    margin: np.ndarray       # (n,) dimensionless, NaN without an envelope
    inside: np.ndarray       # (n,) bool
    intervening: np.ndarray  # (n,) bool: the safety controller overrode the guidance
    events: tuple
    metadata: MappingProxyType

    def __len__(self):
        return len(self.t)

    def __reduce__(self):
        """Pickled (a worker process hands a finished flight to its parent) as its
        columns, events and a plain metadata dict; unpickled read-only again."""
        return (_rebuild, ({name: np.asarray(getattr(self, name)) for name in _COLUMNS},
                           self.events, dict(self.metadata)))


def _rebuild(columns, events, metadata):
    for column in columns.values():
        column.flags.writeable = False
    return FlightData(**columns, events=tuple(Event(*e) for e in events), metadata=MappingProxyType(metadata))


_COLUMNS = {"t": (), "state": (6,), "alpha_cmd": (), "bank_cmd": (), "alpha": (), "bank": (),
            "wind": (2,), "margin": (), "inside": (), "intervening": ()}
_BOOL = ("inside", "intervening")


class FlightRecord:
    """A flight being recorded. metadata: JSON values (scenario, seed, run_index, code
    version, vehicle sha256, ...); capacity: rows preallocated (doubled when full).

    The columns of FlightData (t, state, alpha_cmd, ..., intervening) read as read-only
    views of the rows recorded so far; `events` is a tuple of Event."""

    def __init__(self, metadata=None, capacity=4096):
        self.metadata = _json_copy(dict(metadata or {}), "metadata")
        self._events = []
        self._n = 0
        self._capacity = max(1, int(capacity))
        self._cols = {name: np.empty((self._capacity,) + shape, dtype=bool if name in _BOOL else float)
                      for name, shape in _COLUMNS.items()}
        self._bind()

    def _bind(self):
        c = self._cols
        self._t, self._state, self._alpha_cmd, self._bank_cmd = c["t"], c["state"], c["alpha_cmd"], c["bank_cmd"]
        self._alpha, self._bank, self._wind = c["alpha"], c["bank"], c["wind"]
        self._margin, self._inside, self._intervening = c["margin"], c["inside"], c["intervening"]

    def __len__(self):
        return self._n

    def append(self, t, state, alpha_cmd, bank_cmd, alpha, bank, wind, margin=math.nan,
               inside=False, intervening=False):
        """Record one step: t (s), state (6,), commanded and actual alpha and bank (rad),
        wind (W_x, W_y) ft/s, envelope margin, inside, intervening. Not validated (the
        loop's hot path); times must be non-decreasing."""
        k = self._n
        if k >= self._capacity:
            self._grow()
        self._t[k] = t
        self._state[k] = state
        self._alpha_cmd[k] = alpha_cmd
        self._bank_cmd[k] = bank_cmd
        self._alpha[k] = alpha
        self._bank[k] = bank
        self._wind[k] = wind
        self._margin[k] = margin
        self._inside[k] = inside
        self._intervening[k] = intervening
        self._n = k + 1

    def _grow(self):
        if self._capacity == 0:
            raise RuntimeError("FlightRecord.append after finish()")
        self._capacity *= 2
        for name, col in self._cols.items():
            bigger = np.empty((self._capacity,) + col.shape[1:], dtype=col.dtype)
            bigger[:len(col)] = col
            self._cols[name] = bigger
        self._bind()

    def event(self, t, kind, **detail):
        """Record an event at t (s): kind in EVENT_KINDS, detail as keyword arguments of
        JSON values (e.g. touchdown figures, a failure reason). Events must come in time
        order."""
        if kind not in EVENT_KINDS:
            raise ValueError(f"event kind {kind!r} is not one of {sorted(EVENT_KINDS)}")
        t = float(t)
        if not math.isfinite(t) or (self._events and t < self._events[-1].t):
            raise ValueError(f"event {kind!r} at t = {t} s: times must be finite and non-decreasing")
        self._events.append(Event(t, kind, _json_copy(detail, f"event {kind!r} detail")))

    @property
    def events(self):
        """The events so far, in time order (a tuple of Event)."""
        return tuple(self._events)

    def finish(self):
        """Stop recording; returns the flight as a FlightData of read-only arrays."""
        for name, col in self._cols.items():
            frozen = col[:self._n].copy()
            frozen.flags.writeable = False
            self._cols[name] = frozen
        self._bind()
        self._capacity = 0  # the next append goes to _grow, which refuses
        return FlightData(**self._cols, events=self.events,
                          metadata=MappingProxyType(_json_copy(self.metadata, "metadata")))

    def __getattr__(self, name):
        """The filled rows of a column (t, state, alpha_cmd, ...), as a read-only view."""
        cols = self.__dict__.get("_cols")
        if cols is None or name not in cols:
            raise AttributeError(name)
        view = cols[name][:self._n]
        view.flags.writeable = False
        return view


def _json_copy(value, what):
    """A deep copy of value made of plain JSON types; ValueError if it is not JSON-able
    (NaN and infinities included)."""
    try:
        return json.loads(json.dumps(value, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must hold only JSON values (finite numbers, strings, booleans, None, lists, dicts): {exc}") from None
