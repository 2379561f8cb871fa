"""Interaction logs in MCAP (DESIGN.md section 5).

One log holds a sequence of steps. Per step: 8 frames of each present modality on ``/camera/gray``
(``foxglove.RawImage`` mono8) and ``/camera/depth`` (16UC1 millimetres, little-endian), then the step's
record on ``/rl/step`` (JSON with the JSON schema `STEP_SCHEMA`). The campaign's metadata is an MCAP
metadata record named ``campaign``. Chunks are zstd compressed, about 1 MB.

Determinism: no wall clock is written anywhere. Frame k (0..7) of step s on day d is logged at
``(d * 86400 + (8 s + k) / 10)`` seconds (10 frames/s, paper V-A); the record at its last frame's time.
Chunk boundaries depend only on the message sequence (the chunk size) and on `flush` calls, so two runs
that write the same steps and flush at the same steps write byte-identical files.

Reading does not use the MCAP summary: the data section is parsed record by record with a CRC check per
chunk, so a file whose writer was killed (no footer) is read up to its last complete chunk (FACTS.md).
A step counts only when its record and all frames it announced are present.
"""

from __future__ import annotations

import json
import math
import os
import struct
import zlib
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import zstandard
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import build_file_descriptor_set

from mdarqn_cli.constants import FRAMES, HEIGHT, MODALITIES, N_ACTIONS, WIDTH
from mdarqn_cli.errors import DataError, UserError

TOPICS = {"gray": "/camera/gray", "depth": "/camera/depth"}
STEP_TOPIC = "/rl/step"
METADATA_NAME = "campaign"
#: A complete log ends with every step record in one attachment, so that opening it reads no chunk.
STEPS_ATTACHMENT = "mdarqn/steps.jsonl"
CHUNK_SIZE = 1024 * 1024
FRAME_NS = 100_000_000  # 10 frames/s
DAY_NS = 86_400 * 1_000_000_000
MAX_STEPS_PER_DAY = DAY_NS // (FRAMES * FRAME_NS)
_ENCODING = {"gray": ("mono8", np.dtype(np.uint8)), "depth": ("16UC1", np.dtype("<u2"))}
_CAMERA_FRAME_ID = "head_camera"

_num = {"type": "number"}
_q4 = {"type": "array", "items": _num, "minItems": N_ACTIONS, "maxItems": N_ACTIONS}
#: The JSON schema of one ``/rl/step`` record (written into the log for Foxglove and checked by hand).
STEP_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mdarqn.Step",
    "description": "One decision of the robot: state s (the frames before it), action a, reward r.",
    "type": "object",
    "additionalProperties": False,
    "required": ["day", "step", "episode", "action", "greedy", "reward", "logged_only"],
    "properties": {
        "day": {"type": "integer", "minimum": 0},
        "step": {"type": "integer", "minimum": 0, "description": "0-based within the day"},
        "episode": {"type": "integer", "minimum": 0},
        "action": {"type": "integer", "minimum": 0, "maximum": N_ACTIONS - 1,
                   "description": "0 wait, 1 look, 2 wave, 3 handshake"},
        "greedy": {"type": "boolean"},
        "reward": _num,
        "epsilon": {"type": ["number", "null"]},
        "q_fused": {"oneOf": [_q4, {"type": "null"}]},
        "q": {"oneOf": [{"type": "object", "additionalProperties": _q4}, {"type": "null"}]},
        "attention_mark": {"oneOf": [{"type": "array", "items": _num, "minItems": 2, "maxItems": 2},
                                     {"type": "null"}]},
        "robot_pose": {"oneOf": [{"type": "object", "required": ["yaw", "pitch"],
                                  "additionalProperties": False,
                                  "properties": {"yaw": _num, "pitch": _num}}, {"type": "null"}]},
        "oracle": {"oneOf": [{"type": "object", "required": ["acceptable", "best"],
                              "additionalProperties": False,
                              "properties": {"acceptable": {"type": "array", "items": {"type": "integer"}},
                                             "best": {"type": "integer"}}}, {"type": "null"}]},
        "rewards": {"oneOf": [_q4, {"type": "null"}], "description": "counterfactual reward of each action"},
        "handshake": {"enum": ["success", "failure", None]},
        "logged_only": {"type": "boolean"},
        "extra": {"type": "object"},
        "frames": {"type": "array", "items": {"enum": list(MODALITIES)},
                   "description": "modalities whose 8 frames precede this record (set by the writer)"},
    },
}
_NULLABLE = ("epsilon", "q_fused", "q", "attention_mark", "robot_pose", "oracle", "rewards", "handshake")
_KNOWN = set(STEP_SCHEMA["properties"]) - {"frames"}


# ----------------------------------------------------------------------------------------------- records
def _int(v: Any, name: str, lo: int | None = None, hi: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int | np.integer):
        raise DataError(f"step record: {name} must be an integer, got {v!r}")
    v = int(v)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise DataError(f"step record: {name}={v} outside [{lo}, {hi}]")
    return v


def _float(v: Any, name: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
        raise DataError(f"step record: {name} must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise DataError(f"step record: {name} is not finite ({v})")
    return v


def _bool(v: Any, name: str) -> bool:
    if not isinstance(v, bool | np.bool_):
        raise DataError(f"step record: {name} must be a boolean, got {v!r}")
    return bool(v)


def _floats(v: Any, name: str, n: int) -> list[float]:
    if not isinstance(v, list | tuple | np.ndarray) or len(v) != n:
        raise DataError(f"step record: {name} must be a list of {n} numbers, got {v!r}")
    return [_float(x, f"{name}[{i}]") for i, x in enumerate(v)]


def _json_value(v: Any, name: str) -> Any:
    """Plain JSON (str, finite numbers, bools, None, lists, string-keyed dicts) for the ``extra`` field."""
    if v is None or isinstance(v, str | bool):
        return v
    if isinstance(v, int | np.integer) and not isinstance(v, np.bool_):
        return int(v)
    if isinstance(v, float | np.floating):
        return _float(v, name)
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, list | tuple):
        return [_json_value(x, f"{name}[{i}]") for i, x in enumerate(v)]
    if isinstance(v, dict):
        if not all(isinstance(k, str) for k in v):
            raise DataError(f"step record: {name} has a non-string key")
        return {k: _json_value(x, f"{name}.{k}") for k, x in v.items()}
    raise DataError(f"step record: {name} is not JSON ({type(v).__name__})")


def validate_record(record: dict[str, Any]) -> dict[str, Any]:
    """Check one step record against `STEP_SCHEMA` and return it normalised.

    Normalised: plain Python types, every nullable field present (missing ones become None), no
    ``frames`` (the writer owns that field). Raises `DataError` naming the first bad field.
    """
    if not isinstance(record, dict):
        raise DataError(f"step record must be a dict, got {type(record).__name__}")
    unknown = sorted(set(record) - _KNOWN - {"frames"})
    if unknown:
        raise DataError(f"step record: unknown field(s) {', '.join(unknown)} (put extra keys under 'extra')")
    for key in STEP_SCHEMA["required"]:
        if key not in record:
            raise DataError(f"step record: missing field {key!r}")
    out: dict[str, Any] = {
        "day": _int(record["day"], "day", 0),
        "step": _int(record["step"], "step", 0, MAX_STEPS_PER_DAY - 1),
        "episode": _int(record["episode"], "episode", 0),
        "action": _int(record["action"], "action", 0, N_ACTIONS - 1),
        "greedy": _bool(record["greedy"], "greedy"),
        "reward": _float(record["reward"], "reward"),
    }
    r = {k: record.get(k) for k in _NULLABLE}
    out["epsilon"] = None if r["epsilon"] is None else _float(r["epsilon"], "epsilon")
    out["q_fused"] = None if r["q_fused"] is None else _floats(r["q_fused"], "q_fused", N_ACTIONS)
    if r["q"] is None:
        out["q"] = None
    elif isinstance(r["q"], dict) and all(isinstance(k, str) for k in r["q"]):
        out["q"] = {k: _floats(v, f"q.{k}", N_ACTIONS) for k, v in r["q"].items()}
    else:
        raise DataError(f"step record: q must be a dict stream -> 4 numbers, got {r['q']!r}")
    out["attention_mark"] = (None if r["attention_mark"] is None
                             else _floats(r["attention_mark"], "attention_mark", 2))
    pose = r["robot_pose"]
    if pose is None:
        out["robot_pose"] = None
    elif isinstance(pose, dict) and set(pose) == {"yaw", "pitch"}:
        out["robot_pose"] = {"yaw": _float(pose["yaw"], "robot_pose.yaw"),
                             "pitch": _float(pose["pitch"], "robot_pose.pitch")}
    else:
        raise DataError(f"step record: robot_pose must be {{yaw, pitch}}, got {pose!r}")
    oracle = r["oracle"]
    if oracle is None:
        out["oracle"] = None
    elif isinstance(oracle, dict) and set(oracle) == {"acceptable", "best"} \
            and isinstance(oracle["acceptable"], list | tuple | np.ndarray):
        acc = [_int(a, "oracle.acceptable", 0, N_ACTIONS - 1) for a in oracle["acceptable"]]
        out["oracle"] = {"acceptable": acc, "best": _int(oracle["best"], "oracle.best", 0, N_ACTIONS - 1)}
    else:
        raise DataError(f"step record: oracle must be {{acceptable: [int], best: int}}, got {oracle!r}")
    out["rewards"] = None if r["rewards"] is None else _floats(r["rewards"], "rewards", N_ACTIONS)
    if r["handshake"] not in ("success", "failure", None):
        raise DataError(f"step record: handshake must be 'success', 'failure' or null, "
                        f"got {r['handshake']!r}")
    out["handshake"] = r["handshake"]
    out["logged_only"] = _bool(record["logged_only"], "logged_only")
    if "extra" in record:
        if not isinstance(record["extra"], dict):
            raise DataError("step record: extra must be a dict")
        out["extra"] = _json_value(record["extra"], "extra")
    return out


def frame_time_ns(day: int, step: int, k: int) -> int:
    """Log time of frame k of a step: 10 frames/s, 8 frames per step, days 86,400 s apart."""
    return day * DAY_NS + (step * FRAMES + k) * FRAME_NS


# ------------------------------------------------------------------------------------------------ writer
def _check_frames(frames: np.ndarray | None, modality: str) -> np.ndarray | None:
    if frames is None:
        return None
    want = _ENCODING[modality][1]
    if not isinstance(frames, np.ndarray) or frames.shape != (FRAMES, HEIGHT, WIDTH) \
            or frames.dtype.kind != want.kind or frames.dtype.itemsize != want.itemsize:
        got = f"{getattr(frames, 'dtype', type(frames).__name__)} {getattr(frames, 'shape', '')}"
        raise DataError(f"{modality} frames must be {want.name} [{FRAMES},{HEIGHT},{WIDTH}], got {got}")
    return np.ascontiguousarray(frames, dtype=want)


class InteractionLogWriter:
    """Writes an interaction log (a context manager). `flush` makes everything so far survive a SIGKILL."""

    def __init__(self, path: str | Path, metadata: dict[str, str], *, _resume_from: Path | None = None,
                 _n_steps: int = 0) -> None:
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in metadata.items()):
            raise UserError("log metadata must map strings to strings")
        self.path = Path(path)
        self._tmp = self.path.with_name(self.path.name + ".resume") if _resume_from else self.path
        try:
            self._file = open(self._tmp, "wb")  # noqa: SIM115 -- closed in close()
        except OSError as e:
            raise UserError(f"{self._tmp}: cannot write ({e.strerror})") from None
        self._writer = Writer(self._file, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="mdarqn")
        image_schema = self._writer.register_schema(
            name=RawImage.DESCRIPTOR.full_name, encoding="protobuf",
            data=build_file_descriptor_set(RawImage).SerializeToString())
        self._channels: dict[str, int] = {
            m: self._writer.register_channel(topic=TOPICS[m], message_encoding="protobuf",
                                             schema_id=image_schema) for m in MODALITIES}
        step_schema = self._writer.register_schema(
            name="mdarqn.Step", encoding="jsonschema",
            data=json.dumps(STEP_SCHEMA, sort_keys=True, separators=(",", ":")).encode())
        self._channels["step"] = self._writer.register_channel(
            topic=STEP_TOPIC, message_encoding="json", schema_id=step_schema)
        self._writer.add_metadata(METADATA_NAME, dict(sorted(metadata.items())))
        self._last: tuple[int, int] | None = None
        self._lines: list[bytes] = []  # every record's JSON, for the steps attachment written at close
        self.n_steps = 0
        self._closed = False
        if _resume_from is not None:
            try:
                self._replay_prefix(_resume_from, _n_steps)
            except BaseException:
                self._file.close()
                self._tmp.unlink(missing_ok=True)
                raise
            os.replace(self._tmp, self.path)

    # -- resume
    @classmethod
    def resume(cls, path: str | Path, n_steps: int, metadata: dict[str, str]) -> InteractionLogWriter:
        """Reopen a (possibly killed) log keeping exactly its first `n_steps` complete steps.

        The kept messages are rewritten into a fresh file with the old file's chunk boundaries, so the
        bytes equal those an uninterrupted writer had produced at that point (given the same metadata
        and flushes at the same steps). Raises `DataError` if the file holds fewer steps.
        """
        path = Path(path)
        if not path.exists():
            raise UserError(f"{path}: no such log to resume")
        return cls(path, metadata, _resume_from=path, _n_steps=n_steps)

    def _replay_prefix(self, src: Path, n_steps: int) -> None:
        scan = _Scan(src)
        try:
            self._replay_scan(scan, src, n_steps)
        finally:
            scan.close()

    def _replay_scan(self, scan: _Scan, src: Path, n_steps: int) -> None:
        if n_steps > len(scan.steps) or n_steps < 0:
            raise DataError(f"{src}: cannot resume at step {n_steps}: the log holds {len(scan.steps)} "
                            f"complete steps")
        if n_steps == 0:
            return
        end_msg = scan.steps[n_steps - 1].msg_index  # the last kept message (a record)
        ids = {scan.topic_of[c]: c for c in scan.topic_of}
        remap = {ids[TOPICS["gray"]]: self._channels["gray"], ids[TOPICS["depth"]]: self._channels["depth"],
                 ids[STEP_TOPIC]: self._channels["step"]} if len(ids) == 3 else None
        if remap is None:
            raise DataError(f"{src}: not an interaction log (topics {sorted(ids)})")
        for m in scan.messages[:end_msg + 1]:
            self._writer.add_message(remap[m.channel], log_time=m.log_time, data=scan.message_data(m),
                                     publish_time=m.publish_time, sequence=m.sequence)
            if m.last_in_chunk:  # the old chunk ended here (by size or by a flush): end it here too
                self._writer.flush()
        for s in scan.steps[:n_steps]:
            self._last = (s.record["day"], s.record["step"])
            self._lines.append(scan.messages[s.msg_index].payload or b"")
        self.n_steps = n_steps
        self._file.flush()
        os.fsync(self._file.fileno())

    # -- writing
    def write_step(self, record: dict[str, Any], gray: np.ndarray | None, depth: np.ndarray | None) -> None:
        """Append one step: its frames (8 per present modality), then its validated record."""
        if self._closed:
            raise UserError(f"{self.path}: log writer is closed")
        rec = validate_record(record)
        key = (rec["day"], rec["step"])
        if self._last is not None and key <= self._last:
            raise DataError(f"step record: (day {key[0]}, step {key[1]}) does not follow "
                            f"(day {self._last[0]}, step {self._last[1]})")
        frames = {"gray": _check_frames(gray, "gray"), "depth": _check_frames(depth, "depth")}
        present = [m for m in MODALITIES if frames[m] is not None]
        for m in present:
            enc, dt = _ENCODING[m]
            for k in range(FRAMES):
                t = frame_time_ns(rec["day"], rec["step"], k)
                img = RawImage(frame_id=_CAMERA_FRAME_ID, width=WIDTH, height=HEIGHT, encoding=enc,
                               step=WIDTH * dt.itemsize, data=frames[m][k].tobytes())
                img.timestamp.FromNanoseconds(t)
                self._writer.add_message(self._channels[m], log_time=t, publish_time=t,
                                         sequence=rec["step"] * FRAMES + k,
                                         data=img.SerializeToString(deterministic=True))
        t = frame_time_ns(rec["day"], rec["step"], FRAMES - 1)
        line = json.dumps(dict(rec, frames=present), sort_keys=True, separators=(",", ":"),
                          allow_nan=False).encode()
        self._writer.add_message(self._channels["step"], log_time=t, publish_time=t, sequence=rec["step"],
                                 data=line)
        self._lines.append(line)
        self._last = key
        self.n_steps += 1

    def flush(self) -> None:
        """End the current chunk and fsync: every step written so far is readable after a SIGKILL."""
        self._writer.flush()
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        """Write the steps attachment, the summary (indexes, statistics) and the footer: the log is complete."""
        if self._closed:
            return
        self._writer.flush()  # the steps attachment follows the last chunk
        self._writer.add_attachment(create_time=0, log_time=0, name=STEPS_ATTACHMENT,
                                    media_type="application/x-ndjson",
                                    data=b"".join(x + b"\n" for x in self._lines))
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        self._closed = True

    def __enter__(self) -> InteractionLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ------------------------------------------------------------------------------------------------ reader
_MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_MESSAGE_INDEX, _OP_CHUNK_INDEX, _OP_ATTACHMENT, _OP_ATTACHMENT_INDEX = 7, 8, 9, 0x0A
_OP_METADATA, _OP_METADATA_INDEX, _OP_DATA_END = 0x0C, 0x0D, 0x0F


@dataclass
class _Msg:
    channel: int
    sequence: int
    log_time: int
    publish_time: int
    chunk: int  # index into _Scan.chunks, -1 when outside a chunk
    start: int  # offset of the message data in the chunk's uncompressed bytes (or the file)
    end: int
    last_in_chunk: bool = False
    payload: bytes | None = None  # kept for /rl/step records only (small JSON)


@dataclass
class _Step:
    record: dict[str, Any]
    frames: dict[str, list[int]]  # modality -> message indices of its 8 frames
    msg_index: int  # the record's message index


def _string(buf: memoryview | bytes, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    pos += 4
    if pos + n > len(buf):
        raise ValueError("string runs past its record")
    return bytes(buf[pos:pos + n]).decode("utf-8"), pos + n


class _Scan:
    """The index of a log: chunks, channels, messages, metadata, steps.

    With `verify`, one pass over the data section (every chunk decompressed and CRC-checked; works on a
    killed writer's file). Without, a complete log is indexed from its summary, message indexes and steps
    attachment, and each chunk's CRC is checked when it is first read; other files get the full pass.
    """

    def __init__(self, path: str | Path, verify: bool = True) -> None:
        self.path = Path(path)
        self.steps: list[_Step] = []
        self.data_end = False
        self.lost_chunks = 0
        self.chunks: list[tuple[int, int, str, int]] = []  # (file offset of data, length, compression, size)
        self.messages: list[_Msg] = []
        self.topic_of: dict[int, str] = {}
        self.metadata: dict[str, str] = {}
        self.stopped_at: str | None = None
        try:
            size = self.path.stat().st_size
            self._f = open(self.path, "rb")  # noqa: SIM115 -- the reader keeps it open for random access
        except OSError as e:
            raise DataError(f"{path}: cannot open ({e.strerror})") from None
        if self._f.read(8) != _MAGIC:
            raise DataError(f"{path}: not an MCAP file (bad magic)")
        self._cache: OrderedDict[int, bytes] = OrderedDict()
        self._crc_checked: set[int] = set()
        if not verify and self._read_summary(size):
            self.complete = True
            self.verified = False
            return
        self.verified = True
        self._f.seek(8)
        self.chunks, self.messages, self.topic_of, self.metadata = [], [], {}, {}
        self._read_data_section(size)
        tail_ok = False
        if self.data_end and size >= 8 + 29 + 8:
            self._f.seek(size - 37)
            tail = self._f.read(37)
            tail_ok = tail[0] == _OP_FOOTER and tail[-8:] == _MAGIC
        self.complete = self.data_end and tail_ok and self.lost_chunks == 0
        self.steps = self._assemble_steps()

    def _read_summary(self, size: int) -> bool:
        """Index a complete log from its footer, summary, message indexes and steps attachment (no chunk
        is decompressed; CRCs are checked when a chunk is first read). False: use the full scan."""
        f = self._f
        try:
            if size < 8 + 37:
                return False
            f.seek(size - 37)
            tail = f.read(37)
            if tail[0] != _OP_FOOTER or tail[-8:] != _MAGIC:
                return False
            summary_start = struct.unpack_from("<Q", tail, 9)[0]
            if not 8 < summary_start < size - 37:
                return False
            f.seek(summary_start)
            summary = f.read(size - 37 - summary_start)
            chunk_index, attachment, meta = [], None, None
            p = 0
            while p + 9 <= len(summary):
                op, n = summary[p], struct.unpack_from("<Q", summary, p + 1)[0]
                body = memoryview(summary)[p + 9:p + 9 + n]
                if op == _OP_CHANNEL:
                    self._read_inner(op, body, -1, 0)
                elif op == _OP_CHUNK_INDEX:
                    chunk_index.append(self._chunk_index(body))
                elif op == _OP_ATTACHMENT_INDEX:
                    off, length = struct.unpack_from("<QQ", body, 0)
                    name, _ = _string(body, 40)
                    if name == STEPS_ATTACHMENT:
                        attachment = (off, length)
                elif op == _OP_METADATA_INDEX:
                    off, length = struct.unpack_from("<QQ", body, 0)
                    name, _ = _string(body, 16)
                    if name == METADATA_NAME:
                        meta = (off, length)
                p += 9 + n
            if attachment is None:
                return False
            lines = self._attachment(*attachment)
            if meta is not None:
                f.seek(meta[0] + 9)
                body = f.read(meta[1] - 9)
                _, q = _string(body, 0)
                self.metadata = self._read_map(body, q)
            where: dict[tuple[int, int], tuple[int, int]] = {}
            for ci, (data_offset, clen, comp, usize, indexes) in enumerate(chunk_index):
                self.chunks.append((data_offset, clen, comp, usize))
                f.seek(indexes[0])
                blob = f.read(indexes[1])
                q = 0
                while q + 9 <= len(blob):
                    op, n = blob[q], struct.unpack_from("<Q", blob, q + 1)[0]
                    if op == _OP_MESSAGE_INDEX:
                        (cid,) = struct.unpack_from("<H", blob, q + 9)
                        (nb,) = struct.unpack_from("<I", blob, q + 11)
                        for lt, off in struct.iter_unpack("<QQ", blob[q + 15:q + 15 + nb]):
                            where[(cid, lt)] = (ci, off)
                    q += 9 + n
            channel = {t: c for c, t in self.topic_of.items()}
            for line in lines:
                body = json.loads(line)
                announced = body.pop("frames", [])
                rec = validate_record(body)
                frames = {}
                for mod in announced:
                    idx = []
                    for k in range(FRAMES):
                        lt = frame_time_ns(rec["day"], rec["step"], k)
                        ci, off = where[(channel[TOPICS[mod]], lt)]
                        idx.append(len(self.messages))
                        self.messages.append(_Msg(channel[TOPICS[mod]], 0, lt, lt, ci, off, -1))
                    frames[mod] = idx
                self.steps.append(_Step(rec, frames, -1))
            return True
        except (DataError, KeyError, ValueError, struct.error, IndexError, UnicodeDecodeError):
            self.steps = []
            return False

    @staticmethod
    def _chunk_index(body: memoryview) -> tuple[int, int, str, int, tuple[int, int]]:
        _t0, _t1, start, _length = struct.unpack_from("<QQQQ", body, 0)
        (nmap,) = struct.unpack_from("<I", body, 32)
        p = 36 + nmap
        (mi_length,) = struct.unpack_from("<Q", body, p)
        comp, p = _string(body, p + 8)
        csize, usize = struct.unpack_from("<QQ", body, p)
        data_offset = start + 9 + 28 + 4 + len(comp.encode()) + 8
        return data_offset, csize, comp, usize, (start + _length, mi_length)

    def _attachment(self, offset: int, length: int) -> list[bytes]:
        self._f.seek(offset)
        rec = self._f.read(length)
        if rec[0] != _OP_ATTACHMENT:
            raise ValueError("not an attachment")
        p = 9 + 16
        _, p = _string(rec, p)
        _, p = _string(rec, p)
        (n,) = struct.unpack_from("<Q", rec, p)
        data = rec[p + 8:p + 8 + n]
        (crc,) = struct.unpack_from("<I", rec, p + 8 + n)
        if crc and zlib.crc32(rec[9:p + 8 + n]) != crc:
            raise ValueError("attachment crc")
        return data.splitlines()

    def _read_data_section(self, size: int) -> None:
        f = self._f
        pos = 8
        seen_header = False
        while True:
            head = f.read(9)
            if len(head) < 9:
                self.stopped_at = f"cut at byte {pos}" if head or pos < size else None
                return
            op, n = head[0], struct.unpack_from("<Q", head, 1)[0]
            if n > size - pos - 9:
                self.stopped_at = f"record at byte {pos} cut short"
                return
            if not seen_header and op != _OP_HEADER:
                raise DataError(f"{self.path}: not an MCAP file (no header record)")
            seen_header = True
            if op == _OP_DATA_END:
                self.data_end = True
                return
            if op == _OP_FOOTER:
                return
            body = f.read(n)
            try:
                if op == _OP_CHUNK:
                    self._read_chunk(body, pos + 9)
                elif op in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
                    self._read_inner(op, memoryview(body), -1, pos + 9)
                elif op == _OP_METADATA:
                    name, p = _string(body, 0)
                    if name == METADATA_NAME:
                        self.metadata = self._read_map(body, p)
            except DataError:
                raise
            except Exception:  # a damaged record: the rest of the file cannot be trusted
                self.stopped_at = f"damaged record at byte {pos}"
                return
            pos += 9 + n

    @staticmethod
    def _read_map(body: bytes, p: int) -> dict[str, str]:
        (n,) = struct.unpack_from("<I", body, p)
        p += 4
        end = p + n
        out: dict[str, str] = {}
        while p < end:
            k, p = _string(body, p)
            v, p = _string(body, p)
            out[k] = v
        return out

    def _read_chunk(self, body: bytes, data_offset: int) -> None:
        _t0, _t1, usize, crc = struct.unpack_from("<QQQI", body, 0)
        comp, p = _string(body, 28)
        (clen,) = struct.unpack_from("<Q", body, p)
        p += 8
        try:
            raw = self._decompress(body[p:p + clen], comp, usize)
            if len(raw) != usize or (crc and zlib.crc32(raw) != crc):
                raise ValueError("crc")
        except Exception:
            self.lost_chunks += 1  # a flipped bit loses this chunk only
            return
        idx = len(self.chunks)
        self.chunks.append((data_offset + p, clen, comp, usize))
        before = len(self.messages)
        view = memoryview(raw)
        q = 0
        while q + 9 <= len(view):
            op, n = view[q], struct.unpack_from("<Q", view, q + 1)[0]
            if q + 9 + n > len(view):
                raise ValueError("record runs past its chunk")
            self._read_inner(op, view[q + 9:q + 9 + n], idx, q + 9)
            q += 9 + n
        if len(self.messages) > before:
            self.messages[-1].last_in_chunk = True

    @staticmethod
    def _decompress(data: bytes, comp: str, usize: int) -> bytes:
        if comp == "zstd":
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
        if comp == "":
            return bytes(data)
        raise ValueError(f"unsupported compression {comp!r}")

    def _read_inner(self, op: int, rec: memoryview, chunk: int, offset: int) -> None:
        if op == _OP_CHANNEL:
            (cid,) = struct.unpack_from("<H", rec, 0)
            (_sid,) = struct.unpack_from("<H", rec, 2)
            topic, _ = _string(rec, 4)
            self.topic_of[cid] = topic
        elif op == _OP_MESSAGE:
            cid, seq, lt, pt = struct.unpack_from("<HIQQ", rec, 0)
            payload = bytes(rec[22:]) if self.topic_of.get(cid) == STEP_TOPIC else None
            self.messages.append(_Msg(cid, seq, lt, pt, chunk, offset + 22, offset + len(rec),
                                      payload=payload))

    def message_data(self, m: _Msg) -> bytes:
        if m.chunk < 0:
            self._f.seek(m.start)
            return self._f.read(m.end - m.start)
        raw = self._chunk(m.chunk)
        if m.end < 0:  # indexed from a message index: `start` is the record's offset in the chunk
            op, n = raw[m.start], struct.unpack_from("<Q", raw, m.start + 1)[0]
            if op != _OP_MESSAGE or m.start + 9 + n > len(raw):
                raise DataError(f"{self.path}: a message index points outside its chunk")
            m.start, m.end = m.start + 9 + 22, m.start + 9 + n
        return raw[m.start:m.end]

    def _chunk(self, i: int) -> bytes:
        if i in self._cache:
            self._cache.move_to_end(i)
            return self._cache[i]
        off, clen, comp, usize = self.chunks[i]
        self._f.seek(off)
        try:
            raw = self._decompress(self._f.read(clen), comp, usize)
        except Exception:
            raw = b""
        if len(raw) != usize or (not self.verified and i not in self._crc_checked
                                 and not self._crc_ok(off, comp, raw)):
            raise DataError(f"{self.path}: chunk at byte {off} is damaged (run `mdarqn dataset recover`)")
        self._crc_checked.add(i)
        self._cache[i] = raw
        if len(self._cache) > 6:  # a step spans about 3 chunks: keep two steps' worth
            self._cache.popitem(last=False)
        return raw

    def _crc_ok(self, data_offset: int, comp: str, raw: bytes) -> bool:
        """The chunk's stored CRC (its header sits just before the data) against its bytes."""
        self._f.seek(data_offset - 8 - 4 - len(comp.encode()) - 4)
        (crc,) = struct.unpack("<I", self._f.read(4))
        return crc == 0 or zlib.crc32(raw) == crc

    def _assemble_steps(self) -> list[_Step]:
        """Frames belong to the next record; keep steps whose record and announced frames are all there."""
        by_topic = self.topic_of
        steps: list[_Step] = []
        pending: dict[str, list[int]] = {m: [] for m in MODALITIES}
        modality_of = {TOPICS[m]: m for m in MODALITIES}
        for i, m in enumerate(self.messages):
            topic = by_topic.get(m.channel)
            if topic in modality_of:
                pending[modality_of[topic]].append(i)
            elif topic == STEP_TOPIC:
                try:
                    body = json.loads(m.payload or b"")
                    announced = body.pop("frames", [])
                    rec = validate_record(body)
                except (ValueError, DataError) as e:
                    raise DataError(f"{self.path}: bad step record #{len(steps)}: {e}") from None
                ok = all(len(pending[mod]) == (FRAMES if mod in announced else 0) for mod in MODALITIES)
                ok = ok and all(self.messages[j].log_time == frame_time_ns(rec["day"], rec["step"], k)
                                for mod in announced for k, j in enumerate(pending[mod]))
                if ok:
                    steps.append(_Step(rec, {mod: pending[mod] for mod in announced}, i))
                pending = {mod: [] for mod in MODALITIES}
        return steps

    def frames(self, step: _Step, modality: str) -> np.ndarray | None:
        idx = step.frames.get(modality)
        if idx is None:
            return None
        enc, dt = _ENCODING[modality]
        out = np.empty((FRAMES, HEIGHT, WIDTH), dtype=np.uint8 if modality == "gray" else np.uint16)
        img = RawImage()
        for k, j in enumerate(idx):
            img.ParseFromString(self.message_data(self.messages[j]))
            if img.encoding != enc or img.width != WIDTH or img.height != HEIGHT \
                    or len(img.data) != WIDTH * HEIGHT * dt.itemsize:
                raise DataError(f"{self.path}: {modality} frame {k} of step (day {step.record['day']}, "
                                f"step {step.record['step']}) is not {enc} {WIDTH}x{HEIGHT}")
            out[k] = np.frombuffer(img.data, dtype=dt).reshape(HEIGHT, WIDTH)
        return out

    def close(self) -> None:
        self._f.close()


@dataclass(frozen=True)
class LoggedStep:
    """One step of a log: its record and its frames (None for a modality the step has no frames of)."""

    record: dict[str, Any]
    gray: np.ndarray | None
    depth: np.ndarray | None


class InteractionLogReader:
    """Reads an interaction log: steps in order, random access by index, a killed writer's file too.

    A complete log opens from its index (fast); `verify=True` reads and CRC-checks every chunk first
    (`lost_chunks` then counts damaged ones, whose steps are dropped). An incomplete log always gets the
    full pass, up to its last complete chunk.
    """

    def __init__(self, path: str | Path, verify: bool = False) -> None:
        self.path = Path(path)
        self._scan = _Scan(self.path, verify=verify)
        self.metadata: dict[str, str] = dict(self._scan.metadata)
        #: True when the footer and summary are there (and, verified, no chunk failed its CRC).
        self.complete: bool = self._scan.complete
        self.lost_chunks: int = self._scan.lost_chunks

    def __len__(self) -> int:
        return len(self._scan.steps)

    def __iter__(self):
        for i in range(len(self)):
            yield self.step(i)

    def step(self, i: int) -> LoggedStep:
        """Step i (0-based position in the log) with its decoded frames."""
        if not -len(self) <= i < len(self):
            raise IndexError(f"{self.path}: step {i} out of range ({len(self)} steps)")
        s = self._scan.steps[i]
        return LoggedStep(dict(s.record), self._scan.frames(s, "gray"), self._scan.frames(s, "depth"))

    def record(self, i: int) -> dict[str, Any]:
        """Step i's record without decoding frames."""
        return dict(self._scan.steps[i].record)

    def modalities(self, i: int) -> list[str]:
        """The modalities step i has frames of."""
        return [m for m in MODALITIES if m in self._scan.steps[i].frames]

    def frames(self, i: int, modality: str) -> np.ndarray | None:
        """Step i's frames of one modality (None when it has none)."""
        return self._scan.frames(self._scan.steps[i], modality)

    def records(self) -> list[dict[str, Any]]:
        """All step records, in order, without frames."""
        return [dict(s.record) for s in self._scan.steps]

    def close(self) -> None:
        self._scan.close()

    def __enter__(self) -> InteractionLogReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ------------------------------------------------------------------------------------------ maintenance
def recover(src: str | Path, dst: str | Path) -> int:
    """Rewrite the readable steps of `src` (e.g. a killed writer's file) into a complete, indexed `dst`."""
    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise UserError(f"{dst}: recover writes a new file; choose another output path")
    with InteractionLogReader(src, verify=True) as reader:
        n = len(reader)
        with InteractionLogWriter(dst, reader.metadata) as w:
            for s in reader:
                w.write_step(s.record, s.gray, s.depth)
    return n


def dataset_info(path: str | Path) -> dict[str, Any]:
    """Summary of a log: days, steps, action counts, rewards, handshakes, duration, completeness."""
    with InteractionLogReader(path, verify=True) as reader:
        recs = reader.records()
        info: dict[str, Any] = {"path": str(path), "complete": reader.complete,
                                "lost_chunks": reader.lost_chunks, "metadata": reader.metadata}
    days: dict[int, dict[str, Any]] = {}
    for r in recs:
        d = days.setdefault(r["day"], {"steps": 0, "actions": [0] * N_ACTIONS, "reward": 0.0,
                                       "handshake_successes": 0, "handshake_failures": 0,
                                       "episodes": set()})
        d["steps"] += 1
        d["actions"][r["action"]] += 1
        d["reward"] += r["reward"]
        d["handshake_successes"] += r["handshake"] == "success"
        d["handshake_failures"] += r["handshake"] == "failure"
        d["episodes"].add(r["episode"])
    for d in days.values():
        d["episodes"] = len(d["episodes"])
        d["duration_s"] = d["steps"] * FRAMES * FRAME_NS / 1e9
    info.update(
        days=sorted(days), steps=len(recs),
        actions=[sum(d["actions"][a] for d in days.values()) for a in range(N_ACTIONS)],
        reward=sum(r["reward"] for r in recs),
        handshake_successes=sum(d["handshake_successes"] for d in days.values()),
        handshake_failures=sum(d["handshake_failures"] for d in days.values()),
        duration_s=len(recs) * FRAMES * FRAME_NS / 1e9,
        logged_only=any(r["logged_only"] for r in recs),
        per_day={str(k): v for k, v in sorted(days.items())},
    )
    return info
