"""A small, validating reader of Torch7's binary serialisation (``torch.save``), for the authors' histories.

Written from the format Torch7's ``File.lua`` writes (the ``torchfile`` package is a reference). Nothing
here executes or unpickles anything: only nil, numbers, strings, booleans, tables (with Torch7's
back-references) and numeric tensors/storages are accepted; functions and other classes are rejected.
Every length is checked against the bytes that remain, so a damaged file fails with one clear line.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import numpy as np

from mdarqn_cli.errors import DataError

NIL, NUMBER, STRING, TABLE, TORCH, BOOLEAN = 0, 1, 2, 3, 4, 5
_STORAGE_DTYPES = {
    "torch.DoubleStorage": np.dtype("<f8"), "torch.FloatStorage": np.dtype("<f4"),
    "torch.LongStorage": np.dtype("<i8"), "torch.IntStorage": np.dtype("<i4"),
    "torch.ShortStorage": np.dtype("<i2"), "torch.CharStorage": np.dtype("i1"),
    "torch.ByteStorage": np.dtype("u1"),
}
_TENSORS = {name.replace("Storage", "Tensor"): name for name in _STORAGE_DTYPES}
MAX_DEPTH = 64


class _Reader:
    def __init__(self, data: bytes, source: str) -> None:
        self.data = data
        self.pos = 0
        self.source = source
        self.memo: dict[int, Any] = {}

    def fail(self, what: str) -> DataError:
        return DataError(f"{self.source}: not a readable Torch7 file ({what} at byte {self.pos})")

    def take(self, n: int) -> bytes:
        if n < 0 or self.pos + n > len(self.data):
            raise self.fail(f"{n} bytes wanted, {len(self.data) - self.pos} left")
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def int(self) -> int:
        return struct.unpack("<i", self.take(4))[0]

    def long(self) -> int:
        return struct.unpack("<q", self.take(8))[0]

    def string(self) -> str:
        n = self.int()
        try:
            return self.take(n).decode("utf-8")
        except UnicodeDecodeError:
            raise self.fail("a string that is not UTF-8") from None

    def object(self, depth: int = 0) -> Any:
        if depth > MAX_DEPTH:
            raise self.fail("nesting deeper than 64")
        kind = self.int()
        if kind == NIL:
            return None
        if kind == NUMBER:
            return struct.unpack("<d", self.take(8))[0]
        if kind == STRING:
            return self.string()
        if kind == BOOLEAN:
            return self.int() == 1
        if kind in (TABLE, TORCH):
            index = self.int()
            if index in self.memo:
                return self.memo[index]
            return self.table(index, depth) if kind == TABLE else self.torch(index, depth)
        raise self.fail(f"unsupported object type {kind} (functions and unknown types are refused)")

    def table(self, index: int, depth: int) -> dict[Any, Any]:
        out: dict[Any, Any] = {}
        self.memo[index] = out
        n = self.int()
        if n < 0 or n > (len(self.data) - self.pos) // 8:
            raise self.fail(f"a table of {n} entries")
        for _ in range(n):
            key = self.object(depth + 1)
            value = self.object(depth + 1)
            if isinstance(key, dict | np.ndarray | list) or key is None:
                raise self.fail("a table key that is not a number, string or boolean")
            out[key] = value
        return out

    def torch(self, index: int, depth: int) -> np.ndarray:
        version = self.string()
        cls = self.string() if version.startswith("V ") else version
        if cls in _STORAGE_DTYPES:
            dt = _STORAGE_DTYPES[cls]
            n = self.long()
            if n < 0 or n * dt.itemsize > len(self.data) - self.pos:
                raise self.fail(f"a {cls} of {n} elements")
            arr = np.frombuffer(self.take(n * dt.itemsize), dtype=dt).astype(dt.newbyteorder("="))
            self.memo[index] = arr
            return arr
        if cls in _TENSORS:
            ndim = self.int()
            if not 0 <= ndim <= 16:
                raise self.fail(f"a tensor of {ndim} dimensions")
            size = [self.long() for _ in range(ndim)]
            stride = [self.long() for _ in range(ndim)]
            offset = self.long() - 1
            storage = self.object(depth + 1)
            if ndim == 0 or storage is None:
                arr = np.zeros(0, dtype=_STORAGE_DTYPES[_TENSORS[cls]])
            else:
                if not isinstance(storage, np.ndarray) or min(size) < 0 or min(stride) < 0 or offset < 0:
                    raise self.fail(f"a {cls} with a bad storage, size or stride")
                last = offset + sum((s - 1) * st for s, st in zip(size, stride, strict=True))
                if last >= storage.shape[0] and min(size) > 0:
                    raise self.fail(f"a {cls} reaching past its storage")
                arr = np.lib.stride_tricks.as_strided(
                    storage[offset:], shape=size, strides=[s * storage.itemsize for s in stride]).copy()
            self.memo[index] = arr
            return arr
        raise self.fail(f"unsupported class {cls!r}")


def load(path: str | Path) -> Any:
    """Read one serialised object (binary, little-endian). Tables come back as dicts."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise DataError(f"{path}: cannot read ({e.strerror})") from None
    r = _Reader(data, str(path))
    obj = r.object()
    if r.pos != len(data):
        raise r.fail(f"{len(data) - r.pos} trailing bytes")
    return obj


def as_list(table: Any, source: str) -> list[Any]:
    """A Lua array (a table with keys 1..n) as a Python list; anything else is a `DataError`."""
    if isinstance(table, np.ndarray):
        return table.reshape(-1).tolist()
    if not isinstance(table, dict):
        raise DataError(f"{source}: expected a table, got {type(table).__name__}")
    n = len(table)
    if set(table) != {float(i) for i in range(1, n + 1)}:
        raise DataError(f"{source}: a table whose keys are not 1..{n}")
    return [table[float(i)] for i in range(1, n + 1)]
