"""A record-by-record MCAP scanner that recovers every intact message of a damaged file.

Ordinary MCAP readers (rosbags', the ``mcap`` library's) locate messages through the summary
section at the end of the file, so a cut file yields nothing, and a chunk record is decoded as
a whole, so one damaged byte loses the chunk (rosbags' writer puts up to 1 MiB, i.e. a whole
observation night, in one chunk). This scanner instead walks the data section from the start:

* top-level records are read one after another until the footer or the first damage
  (a record running past the end of the file, an unknown opcode);
* inside an uncompressed chunk the records are read one by one as well, so a cut chunk still
  yields every message before the cut;
* after damage inside a chunk, the chunk's Message Index records (which follow the chunk and
  give every message's offset in it) are used to pick up each message after the damaged one;
* CRCs are checked where the writer filled them in (rosbags writes 0 = "not computed"); the
  messages of a chunk that fails its CRC are dropped, as none of them can be trusted.

Every problem is reported as a ``(kind, detail)`` pair with its byte offset; nothing is
silently skipped. Format reference: the MCAP specification, https://mcap.dev/spec (record
opcodes, field layouts and the 8-byte magic ``0x89 'MCAP' '0' CR LF``).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field

__all__ = ["MAGIC", "McapScan", "ScannedChannel", "ScannedMessage", "ScannedSchema", "scan_mcap"]

MAGIC = b"\x89MCAP0\r\n"

# Record opcodes (MCAP specification, "Records").
OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT = 0x09
OP_ATTACHMENT_INDEX = 0x0A
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F
_KNOWN_OPS = frozenset(range(OP_HEADER, OP_DATA_END + 1))
_RECORD_HEADER = 9  # opcode u8 + content length u64

TRUNCATED = "truncated"
CORRUPT = "corrupt"


class _ShortError(Exception):
    """A field runs past the end of its record (internal)."""


class _BadFieldError(Exception):
    """A field has an impossible value (internal)."""


@dataclass(frozen=True)
class ScannedSchema:
    """A Schema record: ``name`` is the message type, ``data`` its definition text."""

    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class ScannedChannel:
    """A Channel record: ``metadata`` holds e.g. rosbag2's ``offered_qos_profiles``."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class ScannedMessage:
    """A Message record; ``position`` (a sort key, not a byte offset) orders messages as stored."""

    channel_id: int
    log_time_ns: int
    data: bytes
    position: int


@dataclass
class McapScan:
    """Everything recovered from one MCAP file, with the problems met on the way."""

    schemas: dict[int, ScannedSchema] = field(default_factory=dict)
    channels: dict[int, ScannedChannel] = field(default_factory=dict)
    messages: list[ScannedMessage] = field(default_factory=list)
    #: ``(kind, detail)``, kind ``"truncated"`` or ``"corrupt"``.
    problems: list[tuple[str, str]] = field(default_factory=list)
    #: Metadata records by name (rosbag2 stores its metadata.yaml text under "rosbag2").
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    #: Message count of the Statistics record, if the summary was reached.
    statistics_message_count: int | None = None
    #: True if the footer and the closing magic were found.
    complete: bool = False


class _Fields:
    """Little-endian field reader over ``buf[pos:end]`` raising ``_ShortError`` past ``end``."""

    def __init__(self, buf: memoryview, pos: int, end: int) -> None:
        self.buf, self.pos, self.end = buf, pos, end

    def _take(self, size: int) -> memoryview:
        if size < 0 or self.pos + size > self.end:
            raise _ShortError
        view = self.buf[self.pos:self.pos + size]
        self.pos += size
        return view

    def u16(self) -> int:
        return struct.unpack_from("<H", self._take(2))[0]

    def u32(self) -> int:
        return struct.unpack_from("<I", self._take(4))[0]

    def u64(self) -> int:
        return struct.unpack_from("<Q", self._take(8))[0]

    def string(self) -> str:
        try:
            return bytes(self._take(self.u32())).decode("utf-8")
        except UnicodeDecodeError as error:
            raise _BadFieldError(f"string is not UTF-8 ({error.reason})") from None

    def prefixed_bytes(self, width: int = 4) -> bytes:
        size = self.u32() if width == 4 else self.u64()
        return bytes(self._take(size))

    def string_map(self) -> dict[str, str]:
        size = self.u32()
        inner = _Fields(self.buf, self.pos, self.pos + size)
        if inner.end > self.end:
            raise _ShortError
        result = {}
        while inner.pos < inner.end:
            key = inner.string()
            result[key] = inner.string()
        self.pos = inner.end
        return result

    def rest(self) -> bytes:
        return bytes(self._take(self.end - self.pos))


def _decompress(compression: str, data: bytes, uncompressed_size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        from backports import zstd  # rosbags' own dependency on Python < 3.14

        return zstd.decompress(data)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise _BadFieldError(f"unsupported chunk compression {compression!r}")


class _Scanner:
    def __init__(self, data: bytes) -> None:
        self.buf = memoryview(data)
        self.size = len(data)
        self.scan = McapScan()
        self.seen_positions: set[int] = set()
        # The last chunk read: (records, its file offset, damaged?), for Message Index recovery.
        self.chunk: tuple[bytes, int, bool] | None = None

    def problem(self, kind: str, detail: str) -> None:
        self.scan.problems.append((kind, detail))

    def run(self) -> McapScan:
        if bytes(self.buf[:8]) != MAGIC:
            self.problem(CORRUPT, f"no MCAP magic at the start (found {bytes(self.buf[:8])!r})")
            return self.scan
        pos = len(MAGIC)
        while True:
            if pos >= self.size:
                self.problem(TRUNCATED, f"file ends at byte {self.size} before the footer")
                break
            if pos + _RECORD_HEADER > self.size:
                self.problem(TRUNCATED, f"file ends at byte {self.size} inside the record "
                             f"header at byte {pos}")
                break
            opcode = self.buf[pos]
            length = struct.unpack_from("<Q", self.buf, pos + 1)[0]
            if opcode not in _KNOWN_OPS:
                self.problem(CORRUPT, f"unknown record opcode 0x{opcode:02x} at byte {pos}; "
                             "nothing after it can be read")
                break
            start, end = pos + _RECORD_HEADER, pos + _RECORD_HEADER + length
            if end > self.size:
                detail = (f"file ends at byte {self.size} inside the record (opcode "
                          f"0x{opcode:02x}) at byte {pos}, which needs {end} bytes")
                if opcode == OP_CHUNK:
                    recovered = self._chunk(pos, start, self.size, truncated=True)
                    detail += f"; {recovered} messages recovered from that chunk"
                self.problem(TRUNCATED, detail)
                break
            if opcode == OP_FOOTER:
                self._footer(end)
                break
            try:
                self._record(opcode, pos, start, end)
            except _ShortError:
                self.problem(CORRUPT, f"record (opcode 0x{opcode:02x}) at byte {pos}: a field "
                             "runs past the end of the record")
            except _BadFieldError as error:
                self.problem(CORRUPT, f"record (opcode 0x{opcode:02x}) at byte {pos}: {error}")
            pos = end
        return self.scan

    def _footer(self, end: int) -> None:
        if bytes(self.buf[end:end + len(MAGIC)]) != MAGIC:
            self.problem(TRUNCATED, f"closing magic missing after the footer at byte {end}")
        elif end + len(MAGIC) != self.size:
            self.problem(CORRUPT, f"{self.size - end - len(MAGIC)} stray bytes after the "
                         "closing magic")
        else:
            self.scan.complete = True

    def _record(self, opcode: int, pos: int, start: int, end: int) -> None:
        fields = _Fields(self.buf, start, end)
        if opcode == OP_SCHEMA:
            self._schema(fields)
        elif opcode == OP_CHANNEL:
            self._channel(fields)
        elif opcode == OP_MESSAGE:
            self._message(fields, _position(pos), None)
        elif opcode == OP_CHUNK:
            self._chunk(pos, start, end, truncated=False)
        elif opcode == OP_MESSAGE_INDEX:
            self._message_index(fields, pos)
        elif opcode == OP_STATISTICS:
            self.scan.statistics_message_count = fields.u64()
        elif opcode == OP_METADATA:
            name = fields.string()
            self.scan.metadata[name] = fields.string_map()
        elif opcode == OP_DATA_END:
            crc = fields.u32()
            if crc and zlib.crc32(self.buf[:pos]) != crc:
                self.problem(CORRUPT, f"data section CRC mismatch (data end at byte {pos})")

    def _schema(self, fields: _Fields) -> None:
        schema_id = fields.u16()
        schema = ScannedSchema(schema_id, fields.string(), fields.string(),
                               fields.prefixed_bytes())
        self.scan.schemas.setdefault(schema_id, schema)

    def _channel(self, fields: _Fields) -> None:
        channel_id = fields.u16()
        channel = ScannedChannel(channel_id, fields.u16(), fields.string(), fields.string(),
                                 fields.string_map())
        self.scan.channels.setdefault(channel_id, channel)

    def _message(self, fields: _Fields, position: int,
                 time_range: tuple[int, int] | None) -> None:
        channel_id = fields.u16()
        fields.u32()  # sequence
        log_time = fields.u64()
        fields.u64()  # publish time
        if channel_id not in self.scan.channels:
            raise _BadFieldError(f"message on unknown channel {channel_id}")
        if time_range is not None and not time_range[0] <= log_time <= time_range[1]:
            raise _BadFieldError(f"message log time {log_time} ns outside its chunk's "
                                 f"range {time_range[0]}..{time_range[1]}")
        message = ScannedMessage(channel_id, log_time, fields.rest(), position)
        self.seen_positions.add(position)
        self.scan.messages.append(message)

    def _chunk(self, pos: int, start: int, end: int, truncated: bool) -> int:
        """Read the chunk record at ``pos``; return the number of messages recovered."""
        before = len(self.scan.messages)
        self.chunk = None
        fields = _Fields(self.buf, start, end)
        try:
            time_range = (fields.u64(), fields.u64())
            uncompressed_size, crc = fields.u64(), fields.u32()
            compression = fields.string()
            records_size = fields.u64()
        except (_ShortError, _BadFieldError):
            if not truncated:
                self.problem(CORRUPT, f"chunk at byte {pos}: unreadable chunk header")
            return 0
        base = fields.pos
        available = min(records_size, end - base)
        if not truncated and available != records_size:
            self.problem(CORRUPT, f"chunk at byte {pos}: records length {records_size} exceeds "
                         "the chunk record")
        raw = bytes(self.buf[base:base + available])
        if compression and available < records_size:
            return 0  # a cut compressed stream cannot be decoded
        try:
            records = _decompress(compression, raw, uncompressed_size)
        except Exception as error:  # noqa: BLE001 - any codec failure is damage
            self.problem(CORRUPT, f"chunk at byte {pos}: cannot decompress {compression!r} "
                         f"records ({error})")
            return 0
        damaged = self._chunk_records(records, base, pos, time_range, truncated)
        self.chunk = (records, pos, damaged)
        if crc and not truncated and zlib.crc32(records) != crc:
            # Some bytes of the chunk are wrong and nothing says which: none of its messages
            # can be trusted (its schemas and channels are kept, later chunks need them).
            dropped = len(self.scan.messages) - before
            del self.scan.messages[before:]
            self.chunk = None
            self.problem(CORRUPT, f"chunk at byte {pos} fails its CRC: its {dropped} "
                         "messages are not trusted and were dropped")
        return len(self.scan.messages) - before

    def _chunk_records(self, records: bytes, base: int, chunk_pos: int,
                       time_range: tuple[int, int], truncated: bool) -> bool:
        """Read the records of one chunk in order; return True if damage stopped the read."""
        buf = memoryview(records)
        pos = 0
        while pos < len(records):
            where = f"record at byte {base + pos} (in the chunk at byte {chunk_pos})"
            if pos + _RECORD_HEADER > len(records):
                if not truncated:
                    self.problem(CORRUPT, f"{where}: record header cut")
                return True
            opcode = buf[pos]
            length = struct.unpack_from("<Q", buf, pos + 1)[0]
            end = pos + _RECORD_HEADER + length
            if opcode not in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                self.problem(CORRUPT, f"{where}: opcode 0x{opcode:02x} cannot occur in a chunk")
                return True
            if end > len(records):
                if not truncated:
                    self.problem(CORRUPT, f"{where}: length {length} runs past the chunk")
                return True
            fields = _Fields(buf, pos + _RECORD_HEADER, end)
            try:
                if opcode == OP_SCHEMA:
                    self._schema(fields)
                elif opcode == OP_CHANNEL:
                    self._channel(fields)
                else:
                    self._message(fields, _position(chunk_pos, pos), time_range)
            except (_ShortError, _BadFieldError) as error:
                reason = str(error) or "a field runs past the end of the record"
                self.problem(CORRUPT, f"{where}: {reason}")
                return True
            pos = end
        return False

    def _message_index(self, fields: _Fields, pos: int) -> None:
        """Use a Message Index after a damaged chunk to read the messages past the damage."""
        if self.chunk is None or not self.chunk[2]:
            return
        records, chunk_pos, _ = self.chunk
        channel_id = fields.u16()
        entries = fields.u32()
        index = _Fields(fields.buf, fields.pos, fields.pos + entries)
        recovered = 0
        while index.pos < index.end:
            log_time, offset = index.u64(), index.u64()
            if _position(chunk_pos, offset) in self.seen_positions:
                continue
            if self._indexed_message(records, chunk_pos, offset, channel_id, log_time):
                recovered += 1
        if recovered:
            self.problem(CORRUPT, f"message index at byte {pos}: {recovered} messages of "
                         f"channel {channel_id} recovered past the damage")

    def _indexed_message(self, records: bytes, chunk_pos: int, offset: int,
                         channel_id: int, log_time: int) -> bool:
        buf = memoryview(records)
        if offset + _RECORD_HEADER > len(records) or buf[offset] != OP_MESSAGE:
            return False
        end = offset + _RECORD_HEADER + struct.unpack_from("<Q", buf, offset + 1)[0]
        if end > len(records):
            return False
        try:
            if _Fields(buf, offset + _RECORD_HEADER, end).u16() != channel_id:
                return False
            self._message(_Fields(buf, offset + _RECORD_HEADER, end),
                          _position(chunk_pos, offset), (log_time, log_time))
        except (_ShortError, _BadFieldError):
            return False
        return True


def _position(record_pos: int, offset_in_chunk: int = 0) -> int:
    """Storage-order key of a message: its record's file offset, then its offset in a chunk."""
    return (record_pos << 32) + offset_in_chunk


def scan_mcap(data: bytes) -> McapScan:
    """Scan an MCAP file's bytes record by record; see the module docstring."""
    return _Scanner(data).run()
