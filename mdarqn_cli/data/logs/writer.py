"""Writing interaction logs with the mcap library's writer, and resuming a killed writer's file.

Chunks are zstd compressed, about 1 MB (`CHUNK_SIZE`). Chunk boundaries depend only on the message
sequence and on `flush` calls, so two runs that write the same steps and flush at the same steps write
byte-identical files. A complete log ends with every step record in one attachment (`STEPS_ATTACHMENT`)
so that opening it reads no chunk.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import build_file_descriptor_set

from mdarqn_cli.constants import FRAMES, HEIGHT, MODALITIES, WIDTH
from mdarqn_cli.data.logs.index import LogIndex
from mdarqn_cli.data.logs.schema import (
    CAMERA_FRAME_ID,
    CHUNK_SIZE,
    ENCODING,
    METADATA_NAME,
    STEP_SCHEMA,
    STEP_TOPIC,
    STEPS_ATTACHMENT,
    TOPICS,
    check_frames,
    frame_time_ns,
    validate_record,
)
from mdarqn_cli.errors import DataError, UserError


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
        index = LogIndex(src, verify=True)
        try:
            self._replay_index(index, src, n_steps)
        finally:
            index.close()

    def _replay_index(self, index: LogIndex, src: Path, n_steps: int) -> None:
        if n_steps > len(index.steps) or n_steps < 0:
            raise DataError(f"{src}: cannot resume at step {n_steps}: the log holds {len(index.steps)} "
                            f"complete steps")
        if n_steps == 0:
            return
        ids = {topic: c for c, topic in index.channels.items()}
        if len(ids) != 3 or set(ids) != {TOPICS["gray"], TOPICS["depth"], STEP_TOPIC}:
            raise DataError(f"{src}: not an interaction log (topics {sorted(ids)})")
        remap = {ids[TOPICS[m]]: self._channels[m] for m in MODALITIES} | {ids[STEP_TOPIC]: self._channels["step"]}
        end_chunk, end_message = index.steps[n_steps - 1].end or (-1, -1)  # the last kept message (a record)
        for n in range(end_chunk + 1):
            messages = index.chunk_messages(n)
            keep = messages if n < end_chunk else messages[:end_message + 1]
            for m in keep:
                self._writer.add_message(remap[m.channel_id], log_time=m.log_time, data=m.data,
                                         publish_time=m.publish_time, sequence=m.sequence)
            if keep and len(keep) == len(messages):  # the old chunk ended here (by size or a flush): here too
                self._writer.flush()
        for s in index.steps[:n_steps]:
            self._last = (s.record["day"], s.record["step"])
            self._lines.append(s.line)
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
        frames = {"gray": check_frames(gray, "gray"), "depth": check_frames(depth, "depth")}
        present = [m for m in MODALITIES if frames[m] is not None]
        for m in present:
            enc, dt = ENCODING[m]
            for k in range(FRAMES):
                t = frame_time_ns(rec["day"], rec["step"], k)
                img = RawImage(frame_id=CAMERA_FRAME_ID, width=WIDTH, height=HEIGHT, encoding=enc,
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
