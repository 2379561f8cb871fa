"""Reading interaction logs: steps in order, random access by step, a killed writer's file too."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from mdarqn_cli.constants import FRAMES, HEIGHT, MODALITIES, WIDTH
from mdarqn_cli.data.logs.index import IndexedStep, LogIndex
from mdarqn_cli.data.logs.schema import ENCODING
from mdarqn_cli.errors import DataError


@dataclass(frozen=True)
class LoggedStep:
    """One step of a log: its record and its frames (None for a modality the step has no frames of)."""

    record: dict[str, Any]
    gray: np.ndarray | None
    depth: np.ndarray | None


class InteractionLogReader:
    """Reads an interaction log: steps in order, random access by index, a killed writer's file too.

    A complete log opens from its summary and indexes (fast); `verify=True` reads and CRC-checks every
    chunk first (`lost_chunks` then counts damaged ones, whose steps are dropped). An incomplete log
    always gets the full pass, up to its first unreadable record: `stopped_at` (a byte offset) and
    `stop_reason` say where its readable part ends and why.
    """

    def __init__(self, path: str | Path, verify: bool = False) -> None:
        self.path = Path(path)
        self._scan = LogIndex(self.path, verify=verify)
        self.metadata: dict[str, str] = dict(self._scan.metadata)
        #: True when the footer and summary are there (and, verified, no chunk failed its CRC).
        self.complete: bool = self._scan.complete
        self.lost_chunks: int = self._scan.lost_chunks
        #: (byte offset, why) of each damaged chunk or unreadable record that the scan skipped.
        self.damaged: list[tuple[int, str]] = list(self._scan.damaged)
        self.stopped_at: int | None = self._scan.stopped_at
        self.stop_reason: str | None = self._scan.stop_reason

    def __len__(self) -> int:
        return len(self._scan.steps)

    def __iter__(self) -> Iterator[LoggedStep]:
        for i in range(len(self)):
            yield self.step(i)

    def step(self, i: int) -> LoggedStep:
        """Step i (0-based position in the log) with its decoded frames."""
        if not -len(self) <= i < len(self):
            raise IndexError(f"{self.path}: step {i} out of range ({len(self)} steps)")
        s = self._scan.steps[i]
        return LoggedStep(dict(s.record), self._frames(s, "gray"), self._frames(s, "depth"))

    def record(self, i: int) -> dict[str, Any]:
        """Step i's record without decoding frames."""
        return dict(self._scan.steps[i].record)

    def modalities(self, i: int) -> list[str]:
        """The modalities step i has frames of."""
        return [m for m in MODALITIES if m in self._scan.steps[i].frames]

    def frames(self, i: int, modality: str) -> np.ndarray | None:
        """Step i's frames of one modality (None when it has none)."""
        return self._frames(self._scan.steps[i], modality)

    def records(self) -> list[dict[str, Any]]:
        """All step records, in order, without frames."""
        return [dict(s.record) for s in self._scan.steps]

    def _frames(self, step: IndexedStep, modality: str) -> np.ndarray | None:
        if modality not in step.frames:
            return None
        enc, dt = ENCODING[modality]
        out = np.empty((FRAMES, HEIGHT, WIDTH), dtype=np.uint8 if modality == "gray" else np.uint16)
        img = RawImage()
        for k, data in enumerate(self._scan.frame_messages(step, modality)):
            img.ParseFromString(data)
            if img.encoding != enc or img.width != WIDTH or img.height != HEIGHT \
                    or len(img.data) != WIDTH * HEIGHT * dt.itemsize:
                raise DataError(f"{self.path}: {modality} frame {k} of step (day {step.record['day']}, "
                                f"step {step.record['step']}) is not {enc} {WIDTH}x{HEIGHT}")
            out[k] = np.frombuffer(img.data, dtype=dt).reshape(HEIGHT, WIDTH)
        return out

    def close(self) -> None:
        self._scan.close()

    def __enter__(self) -> InteractionLogReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
