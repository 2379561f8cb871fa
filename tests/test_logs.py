"""Interaction logs (DESIGN.md section 5): round trips, random access, killed writers, exact resume."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mdarqn_cli.data.logs import (
    STEP_SCHEMA,
    InteractionLogReader,
    InteractionLogWriter,
    dataset_info,
    frame_time_ns,
    recover,
)
from mdarqn_cli.errors import DataError

ROOT = Path(__file__).resolve().parents[1]
META = {"campaign": "test", "seed": "7"}


def frames_for(i: int) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic, partly compressible frames of step i (so that a step spans more than one chunk)."""
    rng = np.random.default_rng(1000 + i)
    gray = (rng.integers(0, 8, (8, 240, 320), dtype=np.uint8) + np.uint8(i % 200))
    depth = (rng.integers(0, 16, (8, 240, 320), dtype=np.uint16) + np.uint16(500 + 10 * i))
    return gray, depth


def record_for(i: int, day: int = 2) -> dict:
    return {"day": day, "step": i, "episode": i // 7, "action": i % 4, "greedy": i % 3 == 0,
            "reward": 1.0 if i % 4 == 3 and i % 8 == 7 else (-0.1 if i % 4 == 3 else 0.0),
            "epsilon": 0.9, "q_fused": [0.1, 0.2, 0.3, 0.4],
            "q": {"gray": [1, 2, 3, 4], "depth": [4, 3, 2, 1]},
            "attention_mark": [12, 150], "robot_pose": {"yaw": 0.5, "pitch": -0.25},
            "oracle": {"acceptable": [0, 3], "best": 3}, "rewards": [0.0, 0.0, 0.0, 1.0],
            "handshake": ("success" if i % 8 == 7 else "failure") if i % 4 == 3 else None,
            "logged_only": False, "extra": {"note": f"s{i}"}}


WRITER_SCRIPT = r"""
import sys, time
sys.path.insert(0, {root!r})
sys.path.insert(0, {tests!r})
from test_logs import frames_for, record_for, META
from mdarqn_cli.data.logs import InteractionLogWriter
path = sys.argv[1]
n, every, stop_after, extra = (int(a) for a in sys.argv[2:6])
w = InteractionLogWriter(path, META)
for i in range(n):
    w.write_step(record_for(i), *frames_for(i))
    if (i + 1) % every == 0:
        w.flush()
        print("flushed", i + 1, flush=True)
        if i + 1 == stop_after:
            for j in range(i + 1, i + 1 + extra):
                w.write_step(record_for(j), *frames_for(j))
            print("waiting", flush=True)
            time.sleep(600)
w.close()
print("done", flush=True)
"""


def write_in_one_go(path: Path, n: int, every: int) -> None:
    with InteractionLogWriter(path, META) as w:
        for i in range(n):
            w.write_step(record_for(i), *frames_for(i))
            if (i + 1) % every == 0:
                w.flush()


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def run_and_kill(path: Path, n: int, every: int, stop_after: int, extra: int) -> None:
    """A real writer process, killed by SIGKILL while waiting after its flush at `stop_after` steps."""
    script = WRITER_SCRIPT.format(root=str(ROOT), tests=str(ROOT / "tests"))
    proc = subprocess.Popen([sys.executable, "-c", script, str(path), str(n), str(every), str(stop_after),
                             str(extra)], stdout=subprocess.PIPE, text=True)
    try:
        for line in proc.stdout:
            if line.startswith("waiting"):
                break
        else:
            pytest.fail("writer ended without reaching its kill point")
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL


def test_round_trip_and_random_access(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    with InteractionLogWriter(path, META) as w:
        for i in range(6):
            g, d = frames_for(i)
            w.write_step(record_for(i), g if i != 2 else None, d if i != 4 else None)
    r = InteractionLogReader(path)
    assert r.complete and len(r) == 6 and r.metadata == META
    for i in (5, 0, 3, 2, 4):  # out of order: random access
        s = r.step(i)
        g, d = frames_for(i)
        assert s.record["step"] == i and s.record["extra"] == {"note": f"s{i}"}
        assert s.record["q"] == {"gray": [1.0, 2.0, 3.0, 4.0], "depth": [4.0, 3.0, 2.0, 1.0]}
        assert (s.gray is None) == (i == 2) and (s.depth is None) == (i == 4)
        if s.gray is not None:
            assert s.gray.dtype == np.uint8 and np.array_equal(s.gray, g)
        if s.depth is not None:
            assert s.depth.dtype == np.uint16 and np.array_equal(s.depth, d)
    assert [x.record["action"] for x in r] == [0, 1, 2, 3, 0, 1]
    assert [x["action"] for x in r.records()] == [0, 1, 2, 3, 0, 1]


def test_files_are_foxglove_readable_by_mcap_library(tmp_path: Path) -> None:
    """The official reader sees the topics, encodings, schemas and metadata DESIGN section 5 names."""
    from mcap.reader import make_reader

    path = tmp_path / "log.mcap"
    write_in_one_go(path, 2, 100)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: (c.message_encoding, summary.schemas[c.schema_id].name)
                  for c in summary.channels.values()}
        assert topics == {"/camera/gray": ("protobuf", "foxglove.RawImage"),
                          "/camera/depth": ("protobuf", "foxglove.RawImage"),
                          "/rl/step": ("json", "mdarqn.Step")}
        assert summary.statistics.message_count == 2 * (8 + 8 + 1)
        (meta,) = list(reader.iter_metadata())
        assert meta.name == "campaign" and meta.metadata == META
        step_schema = next(s for s in summary.schemas.values() if s.name == "mdarqn.Step")
        assert json.loads(step_schema.data) == STEP_SCHEMA
        times = [m.log_time for _, _, m in reader.iter_messages(topics=["/camera/depth"])]
    # 10 frames/s, day 2 starts 2 x 86,400 s after the epoch: no wall clock.
    assert times[:2] == [2 * 86_400 * 10**9, 2 * 86_400 * 10**9 + 10**8]
    assert times[8] == 2 * 86_400 * 10**9 + 8 * 10**8 == frame_time_ns(2, 1, 0)


def test_same_steps_same_bytes(tmp_path: Path) -> None:
    write_in_one_go(tmp_path / "a.mcap", 5, 2)
    write_in_one_go(tmp_path / "b.mcap", 5, 2)
    assert sha(tmp_path / "a.mcap") == sha(tmp_path / "b.mcap")


@pytest.mark.parametrize("bad, message", [
    ({"action": 4}, "action"), ({"greedy": 1}, "greedy"), ({"reward": float("nan")}, "reward"),
    ({"q_fused": [1, 2, 3]}, "q_fused"), ({"handshake": "maybe"}, "handshake"), ({"colour": 1}, "colour"),
    ({"robot_pose": {"yaw": 1}}, "robot_pose"), ({"oracle": {"acceptable": [5], "best": 0}}, "oracle"),
])
def test_invalid_records_are_rejected(tmp_path: Path, bad: dict, message: str) -> None:
    with InteractionLogWriter(tmp_path / "log.mcap", META) as w:
        with pytest.raises(DataError, match=message):
            w.write_step({**record_for(0), **bad}, None, None)


def test_steps_must_advance_and_frames_must_fit(tmp_path: Path) -> None:
    with InteractionLogWriter(tmp_path / "log.mcap", META) as w:
        w.write_step(record_for(3), None, None)
        with pytest.raises(DataError, match="does not follow"):
            w.write_step(record_for(3), None, None)
        with pytest.raises(DataError, match="gray frames"):
            w.write_step(record_for(4), np.zeros((8, 240, 320), np.uint16), None)
        with pytest.raises(DataError, match="depth frames"):
            w.write_step(record_for(4), None, np.zeros((7, 240, 320), np.uint16))


@pytest.mark.parametrize("stop_after, extra", [(4, 0), (4, 3), (8, 1)])
def test_killed_writer_is_read_to_last_chunk_and_resumes_byte_identically(
        tmp_path: Path, stop_after: int, extra: int) -> None:
    n, every = 12, 4
    reference = tmp_path / "reference.mcap"
    write_in_one_go(reference, n, every)
    killed = tmp_path / "killed.mcap"
    run_and_kill(killed, n, every, stop_after, extra)
    r = InteractionLogReader(killed)
    assert not r.complete
    # Everything flushed survives; of the unflushed steps, at most those whose chunks were full.
    assert stop_after <= len(r) <= stop_after + extra
    for i in range(len(r)):
        s = r.step(i)
        g, d = frames_for(i)
        assert s.record["step"] == i and np.array_equal(s.gray, g) and np.array_equal(s.depth, d)
    r.close()
    # recover: a complete, indexed copy of the readable steps.
    fixed = tmp_path / "fixed.mcap"
    assert recover(killed, fixed) == len(InteractionLogReader(killed))
    assert InteractionLogReader(fixed).complete
    # resume at the checkpoint, finish with the same flush schedule: same bytes as one go.
    w = InteractionLogWriter.resume(killed, stop_after, META)
    for i in range(stop_after, n):
        w.write_step(record_for(i), *frames_for(i))
        if (i + 1) % every == 0:
            w.flush()
    w.close()
    assert sha(killed) == sha(reference)


def test_resume_mid_chunk_matches_one_go(tmp_path: Path) -> None:
    """Resuming where no flush happened (inside a size-ended chunk sequence) still gives the same bytes."""
    reference = tmp_path / "reference.mcap"
    write_in_one_go(reference, 6, 100)
    part = tmp_path / "part.mcap"
    write_in_one_go(part, 6, 100)
    w = InteractionLogWriter.resume(part, 3, META)
    for i in range(3, 6):
        w.write_step(record_for(i), *frames_for(i))
    w.close()
    assert sha(part) == sha(reference)
    with pytest.raises(DataError, match="holds 6"):
        InteractionLogWriter.resume(part, 7, META)
    assert sha(part) == sha(reference) and not (tmp_path / "part.mcap.resume").exists()


def test_corrupt_and_foreign_files_give_one_line_errors(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(DataError, match="not an MCAP file"):
        InteractionLogReader(junk)
    with pytest.raises(DataError, match="cannot open"):
        InteractionLogReader(tmp_path / "missing.mcap")
    # A flipped bit inside a chunk loses that chunk (CRC) and the steps touching it, not the file.
    path = tmp_path / "log.mcap"
    write_in_one_go(path, 6, 1)  # a flush per step: each step in its own chunks
    data = bytearray(path.read_bytes())
    chunks = []
    p = 8
    while p < len(data):
        op, n = data[p], struct.unpack_from("<Q", data, p + 1)[0]
        if op == 6:
            chunks.append(p)
        if op == 0x0F:
            break
        p += 9 + n
    assert len(chunks) >= 6
    target = chunks[len(chunks) // 2] + 9 + 200
    data[target] ^= 0x10
    path.write_bytes(bytes(data))
    r = InteractionLogReader(path, verify=True)
    assert r.lost_chunks == 1 and not r.complete and len(r) == 5
    fast = InteractionLogReader(path)  # indexed from the summary: the damage shows when the chunk is read
    assert fast.complete and len(fast) == 6
    with pytest.raises(DataError, match="damaged"):
        for i in range(6):
            fast.step(i)


def test_dataset_info_counts(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    write_in_one_go(path, 8, 100)
    info = dataset_info(path)
    # steps 0..7: actions cycle 0,1,2,3; handshakes at 3 (failure) and 7 (success).
    assert info["days"] == [2] and info["steps"] == 8 and info["actions"] == [2, 2, 2, 2]
    assert info["handshake_successes"] == 1 and info["handshake_failures"] == 1
    assert info["reward"] == pytest.approx(0.9)
    assert info["duration_s"] == pytest.approx(8 * 0.8) and info["complete"] is True


def test_indexed_open_agrees_with_full_scan(tmp_path: Path) -> None:
    """A complete log opens from its summary and steps attachment; the full CRC-checked pass agrees."""
    path = tmp_path / "log.mcap"
    with InteractionLogWriter(path, META) as w:
        for i in range(5):
            g, d = frames_for(i)
            w.write_step(record_for(i), g, None if i == 1 else d)
            if i == 2:
                w.flush()
    fast, full = InteractionLogReader(path), InteractionLogReader(path, verify=True)
    assert not fast._scan.verified and full._scan.verified and fast._scan.chunks == full._scan.chunks
    assert fast.records() == full.records() and fast.metadata == full.metadata == META
    for i in (4, 1, 0):
        a, b = fast.step(i), full.step(i)
        assert a.record == b.record and np.array_equal(a.gray, b.gray)
        assert (a.depth is None) == (i == 1) and (i == 1 or np.array_equal(a.depth, b.depth))


def test_cut_anywhere_reads_a_correct_prefix(tmp_path: Path) -> None:
    """A file cut at any byte (a writer killed mid-write) gives the steps of its complete chunks, no error."""
    path = tmp_path / "log.mcap"
    write_in_one_go(path, 6, 2)
    data = path.read_bytes()
    counts = []
    for cut in sorted({int(x) for x in np.random.default_rng(3).integers(8, len(data), 40)} | {8, 20}):
        part = tmp_path / "cut.mcap"
        part.write_bytes(data[:cut])
        r = InteractionLogReader(part)
        assert not r.complete
        for i in range(len(r)):
            s = r.step(i)
            assert s.record["step"] == i and np.array_equal(s.depth, frames_for(i)[1])
        counts.append(len(r))
        r.close()
    assert counts == sorted(counts) and counts[0] == 0 and counts[-1] >= 4
