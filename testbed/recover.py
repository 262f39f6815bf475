"""`glideback recover FILE.mcap`: salvage the readable part of a truncated or damaged MCAP
file (the `.part` a killed run leaves, a file cut at any byte, a file with a flipped bit).

The data section is read record by record from the start (https://mcap.dev/spec) and
everything before the first damage is kept: schemas, channels, metadata and messages, in
file order. A chunk counts only whole: it must be complete, decompress to its declared
size, match its CRC (when it has one) and parse; otherwise the damage begins at the
chunk's first byte and nothing from it is kept. Reading stops at the first damage (after
it the record framing cannot be trusted) or at the data-end record; the summary and the
indexes are not needed and a new file gets fresh ones. Attachments (glideback writes
none) are not carried over. The output is written by the `mcap` package's writer (zstd
chunks, CRCs, summary) to `<out>.part` and renamed when complete, so a failed recovery
leaves no partial file; it holds one more metadata record, "glideback.recovered", with
the source file and where and why reading stopped.
"""

import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import zstandard
from mcap.writer import CompressionType, Writer

from testbed.errors import InputError

MAGIC = b"\x89MCAP0\r\n"
RECOVERED_METADATA_NAME = "glideback.recovered"
_MAX_CHUNK_BYTES = 1 << 30  # a larger declared chunk is a damaged size field, not a chunk to allocate
_NAMES = {0x01: "header", 0x02: "footer", 0x03: "schema", 0x04: "channel", 0x05: "message",
          0x06: "chunk", 0x07: "message index", 0x08: "chunk index", 0x09: "attachment",
          0x0A: "attachment index", 0x0B: "statistics", 0x0C: "metadata", 0x0D: "metadata index",
          0x0E: "summary offset", 0x0F: "data end"}


class _Damage(Exception):
    """A record that cannot be read: its text says why."""


@dataclass
class Recovery:
    """What `recover` kept: messages per topic, schema/channel/metadata counts, and
    `damage_offset` (byte offset of the first unreadable record, None when the data
    section is whole) with `damage` saying what was wrong there."""

    source: Path
    out: Path
    messages: dict = field(default_factory=dict)
    schemas: int = 0
    channels: int = 0
    metadata: int = 0
    damage_offset: int = None
    damage: str = ""

    @property
    def total(self):
        return sum(self.messages.values())


class _Cursor:
    """Little-endian fields of one record's content; running past its end is damage."""

    def __init__(self, data):
        self.data, self.pos = data, 0

    def take(self, n):
        if n < 0 or self.pos + n > len(self.data):
            raise _Damage(f"a field of {n} bytes runs past the record's end")
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def unpack(self, fmt):
        s = struct.Struct("<" + fmt)
        return s.unpack(self.take(s.size))

    def string(self):
        try:
            return bytes(self.take(self.unpack("I")[0])).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise _Damage(f"a string that is not UTF-8 ({exc.reason})") from None

    def bytes_(self, width):
        return bytes(self.take(self.unpack(width)[0]))

    def string_map(self):
        inner = _Cursor(self.take(self.unpack("I")[0]))
        out = {}
        while inner.pos < len(inner.data):
            key = inner.string()
            out[key] = inner.string()
        return out


def _records(data, start):
    """(offset, opcode, content) of the records in data from `start` to its end; raises
    _Damage (with the offset in .args[1]) at a record that does not fit."""
    pos = start
    while pos < len(data):
        if len(data) - pos < 9:
            raise _Damage("a record header cut short (file truncated)", pos)
        opcode, length = struct.unpack_from("<BQ", data, pos)
        name = _NAMES.get(opcode)
        if name is None and opcode < 0x80:
            raise _Damage(f"invalid opcode 0x{opcode:02x}", pos)
        if length > len(data) - pos - 9:
            raise _Damage(f"a {name or 'user'} record of {length} bytes with only {len(data) - pos - 9} left "
                          "(file truncated, or its length field damaged)", pos)
        yield pos, opcode, memoryview(data)[pos + 9:pos + 9 + length]
        pos += 9 + length


class _Salvage:
    """Schemas, channels, metadata and messages read so far, keyed by the file's ids."""

    def __init__(self):
        self.schemas, self.channels, self.metadata, self.messages = {}, {}, [], []

    def read(self, opcode, content):
        """Read one data-section record (its content); a chunk's records go through a
        scratch _Salvage first, so that a damaged chunk adds nothing."""
        c = _Cursor(content)
        if opcode == 0x03:
            schema_id, = c.unpack("H")
            name, encoding, body = c.string(), c.string(), c.bytes_("I")
            if schema_id == 0:
                raise _Damage("a schema with the reserved id 0")
            self.schemas.setdefault(schema_id, (name, encoding, body))
        elif opcode == 0x04:
            channel_id, schema_id = c.unpack("HH")
            topic, encoding, meta = c.string(), c.string(), c.string_map()
            if schema_id != 0 and schema_id not in self.schemas:
                raise _Damage(f"channel {topic!r} refers to schema {schema_id}, not defined before it")
            self.channels.setdefault(channel_id, (topic, encoding, schema_id, meta))
        elif opcode == 0x05:
            channel_id, sequence, log_time, publish_time = c.unpack("HIQQ")
            if channel_id not in self.channels:
                raise _Damage(f"a message on channel {channel_id}, not defined before it")
            self.messages.append((channel_id, sequence, log_time, publish_time, bytes(c.data[c.pos:])))
        elif opcode == 0x0C:
            name, meta = c.string(), c.string_map()
            self.metadata.append((name, meta))
        elif opcode == 0x06:
            self._chunk(c)

    def _chunk(self, c):
        _start, _end, size, crc = c.unpack("QQQI")
        compression, records = c.string(), c.bytes_("Q")
        if size > _MAX_CHUNK_BYTES:
            raise _Damage(f"a chunk declaring {size} bytes uncompressed (more than {_MAX_CHUNK_BYTES})")
        if compression == "zstd":
            try:
                if zstandard.frame_content_size(records) not in (-1, size):
                    raise _Damage("a chunk whose zstd frame declares another size than the chunk")
                records = zstandard.ZstdDecompressor().decompress(records, max_output_size=size)
            except zstandard.ZstdError as exc:
                raise _Damage(f"a chunk that does not decompress ({exc})") from None
        elif compression != "":
            raise _Damage(f"a chunk compressed with {compression!r} (only zstd and none are read)")
        if len(records) != size:
            raise _Damage(f"a chunk of {len(records)} bytes, declared {size}")
        if crc and zlib.crc32(records) != crc:
            raise _Damage("a chunk whose CRC does not match its content")
        scratch = _Salvage()
        scratch.schemas, scratch.channels = dict(self.schemas), dict(self.channels)
        for _pos, opcode, content in _records(records, 0):
            if opcode not in (0x03, 0x04, 0x05):
                raise _Damage(f"a {_NAMES.get(opcode, 'user')} record inside a chunk")
            scratch.read(opcode, content)
        self.schemas, self.channels = scratch.schemas, scratch.channels
        self.messages += scratch.messages


def default_out(path):
    """`run-3.mcap.part`, a Dask attempt's `run-3.mcap.<tag>.part` and `run-3.mcap` ->
    `run-3.recovered.mcap` beside them."""
    path = Path(path)
    name = path.name
    if name.endswith(".part"):
        name = name.removesuffix(".part")
        head, dot, tag = name.rpartition(".")
        if dot and head.endswith(".mcap") and tag and tag != "mcap":
            name = head
    stem = name.removesuffix(".mcap")
    return path.with_name(f"{stem}.recovered.mcap")


def scan(path):
    """(_Salvage, damage offset or None, damage text) of an MCAP file. InputError if it
    cannot be read or does not start with the MCAP magic."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{path}: cannot read the MCAP file ({exc.strerror})") from None
    if data[:len(MAGIC)] != MAGIC:
        raise InputError(f"{path}: not an MCAP file (expected the 8-byte magic {MAGIC!r} at the start, "
                         f"found {data[:len(MAGIC)]!r})")
    salvage, offset, damage = _Salvage(), len(MAGIC), "the file ends without a data-end record (truncated)"
    records = _records(data, len(MAGIC))
    try:
        for offset, opcode, content in records:
            if opcode in (0x0F, 0x02):  # data end (or a footer): every message is behind us
                return salvage, None, ""
            try:
                salvage.read(opcode, content)
            except _Damage as exc:
                raise _Damage(f"{_NAMES[opcode]} record: {exc.args[0]}", offset) from None
        offset = len(data)
    except _Damage as exc:
        damage, offset = exc.args
    return salvage, offset, damage


def recover(path, out=None):
    """Rewrite the readable records of the MCAP file `path` into a new, valid MCAP file
    `out` (default `default_out(path)`); returns the Recovery."""
    path = Path(path)
    out = Path(out) if out is not None else default_out(path)
    if out.resolve() == path.resolve():
        raise InputError(f"{path}: --out is the damaged file itself; recover writes a new file")
    salvage, offset, damage = scan(path)
    result = Recovery(path, out, damage_offset=offset, damage=damage, metadata=len(salvage.metadata))
    part = out.with_name(out.name + ".part")
    try:
        with open(part, "wb") as stream:
            writer = Writer(stream, compression=CompressionType.ZSTD)
            writer.start(profile="", library="glideback recover")
            schema_ids, channel_ids, topics = {}, {}, {}
            for old, (name, encoding, body) in salvage.schemas.items():
                schema_ids[old] = writer.register_schema(name, encoding, body)
            for old, (topic, encoding, schema_id, meta) in salvage.channels.items():
                channel_ids[old] = writer.register_channel(topic, encoding, schema_ids.get(schema_id, 0), meta)
                topics[old] = topic
                result.messages.setdefault(topic, 0)
            for name, meta in salvage.metadata:
                writer.add_metadata(name, meta)
            for channel_id, sequence, log_time, publish_time, data in salvage.messages:
                writer.add_message(channel_ids[channel_id], log_time, data, publish_time, sequence)
                result.messages[topics[channel_id]] += 1
            writer.add_metadata(RECOVERED_METADATA_NAME, {
                "source": str(path), "messages": str(len(salvage.messages)),
                "damage_offset": "" if offset is None else str(offset), "damage": damage})
            writer.finish()
        os.replace(part, out)
    except BaseException:
        part.unlink(missing_ok=True)
        raise
    result.schemas, result.channels = len(salvage.schemas), len(salvage.channels)
    return result


def cli(args):
    """`glideback recover FILE [--out FILE]`: exit 0 when the new file is written."""
    r = recover(args.file, args.out)
    where = ("the data section is whole" if r.damage_offset is None
             else f"damage begins at byte {r.damage_offset}: {r.damage}")
    print(f"{r.source}: {where}")
    print(f"recovered {r.total} messages, {r.schemas} schemas, {r.channels} channels, {r.metadata} metadata records "
          f"into {r.out}")
    width = max((len(t) for t in r.messages), default=0)
    for topic, n in r.messages.items():
        print(f"  {topic:<{width}}  {n}")
    return 0
