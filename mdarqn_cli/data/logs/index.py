"""The index of an interaction log, built over the mcap library's records (FACTS.md, MCAP).

A complete log (footer, summary, steps attachment) is indexed with the library's seeking reader
(`mcap.reader.make_reader`): the chunk indexes, each chunk's message indexes, the ``campaign`` metadata
record and the steps attachment. No chunk is decompressed at open; a chunk's CRC is checked the first
time it is read. Any other file (a killed writer's, a damaged one), and any file with ``verify=True``,
is read in file order with the library's `StreamReader` (CRCs checked), chunk by chunk: a chunk that
fails its check is lost alone, and the first record that cannot be read ends the scan, with
`LogIndex.stopped_at` and `LogIndex.stop_reason` saying where and why.

The index maps each step to its record and to the chunk of each of its frames; a frame is found in its
decoded chunk by (channel, log time), which `frame_time_ns` makes unique. Decoded chunks are kept in a
small LRU cache (a step spans about 3 chunks).
"""

from __future__ import annotations

import io
import itertools
import json
import os
import struct
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    Footer,
    Header,
    McapRecord,
    Message,
    MessageIndex,
    Metadata,
)
from mcap.stream_reader import MAGIC_SIZE, StreamReader, breakup_chunk, read_magic

from mdarqn_cli.constants import FRAMES, MODALITIES
from mdarqn_cli.data.logs.schema import (
    METADATA_NAME,
    STEP_TOPIC,
    STEPS_ATTACHMENT,
    TOPICS,
    frame_time_ns,
    validate_record,
)
from mdarqn_cli.errors import DataError

_RECORD_HEAD = 9  # opcode (1 byte) + record length (8 bytes), MCAP's framing of every record
_CACHED_CHUNKS = 6  # two steps' worth


@dataclass(frozen=True)
class IndexedStep:
    """One complete step: its record, the chunk of each of its frames, and where its record lies."""

    record: dict[str, Any]
    frames: dict[str, tuple[int, ...]]  # modality -> chunk number of each of its 8 frames
    line: bytes  # the record as logged (JSON)
    end: tuple[int, int] | None  # (chunk number, message position in it) of the record; scans only


def _record_size(record: McapRecord) -> int:
    """Bytes the record takes in a file, by the library's own serializer."""
    builder = RecordBuilder()
    record.write(builder)
    return builder.count


class LogIndex:
    """Steps, chunks, channels and metadata of one log, and random access to its messages."""

    def __init__(self, path: str | Path, verify: bool = False) -> None:
        self.path = Path(path)
        self.steps: list[IndexedStep] = []
        self.chunks: list[int] = []  # file offset of each readable chunk record, in file order
        self.channels: dict[int, str] = {}  # channel id -> topic
        self.metadata: dict[str, str] = {}
        #: (file offset, why) of each chunk that failed its check or record that could not be read.
        self.damaged: list[tuple[int, str]] = []
        #: Where the readable part of an incomplete file ends (a byte offset), and why; None if complete.
        self.stopped_at: int | None = None
        self.stop_reason: str | None = None
        self.complete = False
        self.verified = False  # every chunk was read and CRC-checked at open
        try:
            self._size = self.path.stat().st_size
            self._f = open(self.path, "rb")  # noqa: SIM115 -- kept open for random access; see close()
        except OSError as e:
            raise DataError(f"{path}: cannot open ({e.strerror})") from None
        try:
            read_magic(ReadDataStream(self._f))
        except Exception:
            self._f.close()
            raise DataError(f"{path}: not an MCAP file (bad magic)") from None
        self._cache: OrderedDict[int, dict[tuple[int, int], bytes]] = OrderedDict()
        self._crc_checked: set[int] = set()
        if not verify and self._open_indexed():
            self.complete = True
            return
        try:
            self._scan()
        except BaseException:
            self._f.close()
            raise
        self.verified = True
        self._crc_checked = set(range(len(self.chunks)))

    @property
    def lost_chunks(self) -> int:
        """Chunks that failed their check, and unreadable records the scan skipped over."""
        return len(self.damaged)

    # -- a complete log: the library's summary and indexes
    def _open_indexed(self) -> bool:
        """Index a complete log from its summary. False when the file has none that fits (then scan)."""
        f = self._f
        try:
            f.seek(0)
            reader = make_reader(f)
            summary = reader.get_summary()
            f.seek(-MAGIC_SIZE, io.SEEK_END)
            read_magic(ReadDataStream(f))  # the library's get_summary does not check the closing magic
            if summary is None:
                return False
            steps_index = [a for a in summary.attachment_indexes if a.name == STEPS_ATTACHMENT]
            if len(steps_index) != 1:
                return False
            lines = self._steps_attachment(steps_index[0])
            self.metadata = next((dict(m.metadata) for m in reader.iter_metadata()
                                  if m.name == METADATA_NAME), {})
            self.channels = {c.id: c.topic for c in summary.channels.values()}
            where: dict[tuple[int, int], int] = {}  # (channel, log time) -> chunk number
            for n, ci in enumerate(sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)):
                self.chunks.append(ci.chunk_start_offset)
                for mi in self._message_indexes(ci):
                    for log_time, _ in mi.records:
                        where[(mi.channel_id, log_time)] = n
            channel = {t: c for c, t in self.channels.items()}
            for line in lines:
                body = json.loads(line)
                announced = body.pop("frames", [])
                rec = validate_record(body)
                frames = {mod: tuple(where[(channel[TOPICS[mod]], frame_time_ns(rec["day"], rec["step"], k))]
                                     for k in range(FRAMES)) for mod in announced}
                self.steps.append(IndexedStep(rec, frames, line, None))
            return True
        except Exception:  # no usable summary (a killed writer's file, damage): the full scan decides
            self.steps, self.chunks, self.channels, self.metadata = [], [], {}, {}
            return False

    def _steps_attachment(self, index: AttachmentIndex) -> list[bytes]:
        self._f.seek(index.offset)
        record = next(StreamReader(self._f, skip_magic=True).records)
        if not isinstance(record, Attachment):
            raise McapError("the steps attachment index points at another record")
        # mcap 1.6 reads an attachment's CRC without checking it (records.Attachment.read): compare the
        # stored CRC with the one the library's serializer computes for what it read.
        self._f.seek(index.offset + index.length - 4)
        stored = self._f.read(4)
        builder = RecordBuilder()
        record.write(builder)
        if stored != b"\0\0\0\0" and stored != builder.end()[-4:]:
            raise McapError("the steps attachment fails its CRC")
        return record.data.splitlines()

    def _message_indexes(self, ci: ChunkIndex) -> list[MessageIndex]:
        if not ci.message_index_offsets:
            return []
        self._f.seek(min(ci.message_index_offsets.values()))
        blob = io.BytesIO(self._f.read(ci.message_index_length))
        out = list(itertools.islice(StreamReader(blob, skip_magic=True).records, len(ci.message_index_offsets)))
        if not all(isinstance(r, MessageIndex) for r in out):
            raise McapError("a chunk's message index offsets point at other records")
        return out  # type: ignore[return-value]

    # -- any file: the library's records in file order
    def _scan(self) -> None:
        """One pass over the data section, chunk by chunk; the first unreadable record ends it."""
        f = self._f
        f.seek(0)
        records = StreamReader(f, emit_chunks=True, validate_crcs=True).records
        pending: dict[str, list[tuple[int, int]]] = {m: [] for m in MODALITIES}  # (chunk, log time)
        pos, footer = MAGIC_SIZE, False
        while not footer:
            head = os.pread(f.fileno(), _RECORD_HEAD, pos)  # the header the library is about to read
            if len(head) < _RECORD_HEAD:
                self._stop(pos, "the file ends here, with no footer (its writer did not finish)" if not head
                           else "the file ends inside a record header (cut short)")
                return
            opcode, length = struct.unpack("<BQ", head)
            if pos + _RECORD_HEAD + length > self._size:
                self._stop(pos, f"a {_op_name(opcode)} record claims {length} bytes but the file ends at byte "
                                f"{self._size} (cut short, or a damaged record header)")
                return
            try:
                record = next(records)
            except Exception as e:  # at the cut anything can be raised, not only end-of-file (FACTS.md)
                self._stop(pos, f"unreadable {_op_name(opcode)} record ({type(e).__name__}: {e})")
                return
            end = f.tell()
            start = end - _record_size(record)
            if start != pos:  # the library skips records it does not know: a damaged opcode
                self.damaged.append((pos, f"unreadable record (opcode {opcode:#04x}), {start - pos} bytes "
                                          f"skipped"))
            if pos == MAGIC_SIZE and not isinstance(record, Header):
                raise DataError(f"{self.path}: not an MCAP file (no header record)")
            if isinstance(record, Chunk):
                self._scan_chunk(record, start, pending)
            elif isinstance(record, Channel):
                self.channels[record.id] = record.topic
            elif isinstance(record, Metadata) and record.name == METADATA_NAME:
                self.metadata = dict(record.metadata)
            footer = isinstance(record, Footer)
            pos = end
        try:  # the closing magic
            next(records)
        except StopIteration:
            self.complete = not self.damaged
        except Exception:
            self._stop(pos, "no MCAP magic after the footer")

    def _scan_chunk(self, chunk: Chunk, start: int,
                    pending: dict[str, list[tuple[int, int]]]) -> None:
        try:
            inner = breakup_chunk(chunk, validate_crc=True)
        except Exception as e:
            self.damaged.append((start, f"chunk fails its check ({type(e).__name__}: {e})"))
            return  # a flipped bit loses this chunk only
        n = len(self.chunks)
        self.chunks.append(start)
        modality_of = {TOPICS[m]: m for m in MODALITIES}
        messages = [r for r in inner if isinstance(r, Message)]
        self.channels.update({r.id: r.topic for r in inner if isinstance(r, Channel)})
        for j, m in enumerate(messages):
            topic = self.channels.get(m.channel_id)
            if topic in modality_of:
                pending[modality_of[topic]].append((n, m.log_time))
            elif topic == STEP_TOPIC:
                self._close_step(m.data, (n, j), pending)
                for mod in MODALITIES:
                    pending[mod] = []

    def _close_step(self, line: bytes, end: tuple[int, int], pending: dict[str, list[tuple[int, int]]]) -> None:
        """Frames belong to the next record; keep the step if its record and announced frames are all there."""
        try:
            body = json.loads(line)
            announced = body.pop("frames", [])
            rec = validate_record(body)
        except (ValueError, DataError) as e:
            raise DataError(f"{self.path}: bad step record #{len(self.steps)}: {e}") from None
        ok = all(len(pending[mod]) == (FRAMES if mod in announced else 0) for mod in MODALITIES)
        ok = ok and all(t == frame_time_ns(rec["day"], rec["step"], k)
                        for mod in announced for k, (_, t) in enumerate(pending[mod]))
        if ok:
            frames = {mod: tuple(c for c, _ in pending[mod]) for mod in announced}
            self.steps.append(IndexedStep(rec, frames, line, end))

    def _stop(self, pos: int, reason: str) -> None:
        self.stopped_at, self.stop_reason = pos, reason

    # -- random access
    def chunk_messages(self, n: int) -> list[Message]:
        """The messages of readable chunk n, in file order (its CRC checked on first read)."""
        off = self.chunks[n]
        try:
            self._f.seek(off + _RECORD_HEAD)
            chunk = Chunk.read(ReadDataStream(self._f))
            inner = breakup_chunk(chunk, validate_crc=n not in self._crc_checked)
        except Exception:
            raise DataError(f"{self.path}: chunk at byte {off} is damaged (run `mdarqn dataset recover`)") \
                from None
        self._crc_checked.add(n)
        return [r for r in inner if isinstance(r, Message)]

    def message(self, n: int, channel: int, log_time: int) -> bytes:
        """The data of the message of `channel` logged at `log_time`, which chunk n holds."""
        if n in self._cache:
            self._cache.move_to_end(n)
            found = self._cache[n]
        else:
            found = {(m.channel_id, m.log_time): m.data for m in self.chunk_messages(n)}
            self._cache[n] = found
            if len(self._cache) > _CACHED_CHUNKS:
                self._cache.popitem(last=False)
        try:
            return found[(channel, log_time)]
        except KeyError:
            raise DataError(f"{self.path}: the index points at a message that chunk {n} does not hold") from None

    def frame_messages(self, step: IndexedStep, modality: str) -> Iterator[bytes]:
        """The 8 RawImage messages of one step's modality, in frame order."""
        channel = next(c for c, t in self.channels.items() if t == TOPICS[modality])
        rec = step.record
        for k, n in enumerate(step.frames[modality]):
            yield self.message(n, channel, frame_time_ns(rec["day"], rec["step"], k))

    def close(self) -> None:
        self._f.close()


def _op_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower().replace("_", " ")
    except ValueError:
        return f"unknown (opcode {opcode:#04x})"
