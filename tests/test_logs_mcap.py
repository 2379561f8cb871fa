"""Interaction logs read through the mcap library: where a damaged log's readable part ends, and the
cases the library does not cover by itself (a skipped unknown record, an attachment's CRC)."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from test_logs import META, frames_for, record_for, run_and_kill, write_in_one_go

from mdarqn_cli.data.logs import InteractionLogReader, dataset_info


def chunk_layout(path: Path) -> list[tuple[int, int]]:
    """(file offset, step records it holds) of each chunk, from the library's summary of a complete log."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        step_channel = next(c.id for c in summary.channels.values() if c.topic == "/rl/step")
        out = []
        for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            n = 0
            if step_channel in ci.message_index_offsets:
                f.seek(ci.message_index_offsets[step_channel])
                n = len(next(StreamReader(f, skip_magic=True).records).records)
            out.append((ci.chunk_start_offset, n))
    return out


def steps_before(layout: list[tuple[int, int]], offset: int) -> int:
    return sum(n for off, n in layout if off < offset)


def test_damaged_record_length_reports_where_the_readable_part_ends(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from mdarqn_cli.cli.main import main

    path = tmp_path / "log.mcap"
    write_in_one_go(path, 6, 1)  # a flush per step: each step in its own chunks
    layout = chunk_layout(path)
    bad = layout[len(layout) // 2][0]
    data = bytearray(path.read_bytes())
    data[bad + 1:bad + 9] = struct.pack("<Q", 2**40)  # the chunk's record length, past the end of the file
    path.write_bytes(bytes(data))
    # Opened from its indexes, the log needs no record length: all its steps read.
    with InteractionLogReader(path) as r:
        assert r.complete and [s.record["step"] for s in r] == list(range(6))
    # The file-order pass cannot go past the damaged header, and says so.
    with InteractionLogReader(path, verify=True) as r:
        assert not r.complete and r.stopped_at == bad and "claims 1099511627776 bytes" in r.stop_reason
        assert 0 < len(r) == steps_before(layout, bad) < 6
        assert [s.record["step"] for s in r] == list(range(len(r)))
    info = dataset_info(path)
    assert info["stopped_at"] == bad and info["steps"] == steps_before(layout, bad)
    main(["dataset", "info", str(path)])
    assert f"readable up to byte {bad}: a chunk record claims" in capsys.readouterr().out
    main(["dataset", "recover", str(path), str(tmp_path / "fixed.mcap")])
    out = capsys.readouterr().out
    assert f"readable up to byte {bad}" in out and f"{steps_before(layout, bad)} steps recovered" in out
    assert InteractionLogReader(tmp_path / "fixed.mcap").complete


def test_damaged_opcode_loses_that_chunk_and_says_where(tmp_path: Path) -> None:
    """The library's StreamReader skips a record of unknown opcode without a word; the index notices."""
    path = tmp_path / "log.mcap"
    write_in_one_go(path, 6, 1)
    layout = chunk_layout(path)
    bad = layout[len(layout) // 2][0]
    data = bytearray(path.read_bytes())
    data[bad] = 0x7F  # not an MCAP opcode
    path.write_bytes(bytes(data))
    with open(path, "rb") as f:  # the library alone: one chunk fewer, no error
        chunks = sum(isinstance(x, Chunk) for x in StreamReader(f, emit_chunks=True, validate_crcs=True).records)
    assert chunks == len(layout) - 1
    r = InteractionLogReader(path, verify=True)
    assert not r.complete and r.lost_chunks == 1 and r.damaged[0][0] == bad
    assert "opcode 0x7f" in r.damaged[0][1] and r.stopped_at is None
    kept = [s.record["step"] for s in r]
    assert len(kept) == 5 and kept == sorted(kept) and kept[-1] == 5  # later chunks are still read
    for i, step in enumerate(kept):
        assert (r.step(i).depth == frames_for(step)[1]).all()


def test_library_does_not_check_attachment_crcs(tmp_path: Path) -> None:
    """mcap 1.6 reads an attachment's CRC without checking it; a damaged steps attachment is caught here
    and the log is read from its chunks instead."""
    path = tmp_path / "log.mcap"
    write_in_one_go(path, 4, 100)
    data = bytearray(path.read_bytes())
    at = data.rindex(b'"action":0')  # inside the steps attachment (the last record of the data section)
    data[at + len('"action":')] ^= 0x01  # "action":1, still valid JSON
    path.write_bytes(bytes(data))
    with open(path, "rb") as f:
        (attachment,) = list(make_reader(f, validate_crcs=True).iter_attachments())
    assert b'"action":1' in attachment.data.splitlines()[0]  # the library hands the damaged bytes on
    r = InteractionLogReader(path)
    assert [x["action"] for x in r.records()] == [record_for(i)["action"] for i in range(4)]
    assert r.metadata == META and len(r) == 4


def test_killed_writer_reports_no_footer_at_the_end_of_what_it_flushed(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    run_and_kill(path, 12, 4, 4, 0)  # killed just after its flush at step 4
    r = InteractionLogReader(path)
    assert not r.complete and len(r) == 4 and r.lost_chunks == 0
    assert r.stopped_at == path.stat().st_size and "no footer" in r.stop_reason


def test_a_cut_inside_a_chunk_stops_at_that_chunk(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    write_in_one_go(path, 6, 2)
    layout = chunk_layout(path)
    data = path.read_bytes()
    for off, _ in layout[1:]:
        part = tmp_path / "cut.mcap"
        part.write_bytes(data[:off + 100])
        r = InteractionLogReader(part)
        assert r.stopped_at == off and "cut short" in r.stop_reason and r.lost_chunks == 0
        assert len(r) == steps_before(layout, off)
        r.close()


def test_a_damaged_closing_magic_makes_the_log_incomplete(tmp_path: Path) -> None:
    """The library's summary reader does not look at the closing magic; the index does."""
    path = tmp_path / "log.mcap"
    write_in_one_go(path, 3, 100)
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF
    path.write_bytes(bytes(data))
    with open(path, "rb") as f:
        assert make_reader(f).get_summary() is not None
    with InteractionLogReader(path) as r:
        assert not r.complete and len(r) == 3 and r.stopped_at == len(data) - 8
        assert "magic" in r.stop_reason
