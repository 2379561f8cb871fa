"""DeepHRI importer (DESIGN.md section 5): the real histories, small frame trees, precise mismatch reports."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from mdarqn_cli.data import torch7
from mdarqn_cli.data.deephri import import_deephri, load_histories, parse_days
from mdarqn_cli.data.logs import InteractionLogReader, dataset_info
from mdarqn_cli.errors import DataError, UserError

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "deephri"
if not REAL.exists():
    REAL = Path("/work/shared/data/deephri")

# FACTS.md: per day, steps, [wait, look, wave, handshake], successful / failed handshakes.
FACTS = {1: (2009, [503, 502, 502, 502], 83, 409), 2: (2009, [503, 502, 502, 502], 119, 367),
         3: (620, [155, 155, 155, 155], 2, 153), 4: (2009, [533, 565, 510, 401], 82, 319),
         5: (2009, [622, 626, 376, 385], 121, 261), 6: (809, [209, 207, 198, 195], 44, 151),
         7: (583, [188, 171, 108, 116], 40, 76), 8: (1105, [276, 276, 276, 277], 92, 183),
         9: (100, [7, 41, 18, 34], 34, 0), 10: (422, [100, 119, 105, 98], 42, 56),
         11: (192, [75, 56, 31, 30], 30, 0), 12: (46, [12, 12, 11, 11], 4, 7),
         13: (1009, [234, 287, 231, 257], 113, 144), 14: (1009, [229, 284, 228, 268], 95, 172)}


def t7_table(values: list) -> bytes:
    """Torch7's binary encoding of a Lua array, written by hand from File.lua's format (index 1 upwards)."""
    counter = [0]

    def enc(v) -> bytes:
        if isinstance(v, list):
            counter[0] += 1
            head = struct.pack("<iii", 3, counter[0], len(v))
            return head + b"".join(struct.pack("<id", 1, float(i + 1)) + enc(x) for i, x in enumerate(v))
        return struct.pack("<id", 1, float(v))

    return enc(values)


def write_histories(src: Path, actions: dict[int, list[int]], rewards: dict[int, list[float]]) -> None:
    (src / "action_history.dat").write_bytes(t7_table([actions.get(d, []) for d in range(1, 15)]))
    (src / "reward_history.dat").write_bytes(t7_table([rewards.get(d, []) for d in range(1, 15)]))


def write_frames(src: Path, day: int, steps: int, rgb: bool = False, size: tuple[int, int] = (320, 240)) -> None:
    (src / "Depth" / f"ep{day}").mkdir(parents=True, exist_ok=True)
    for s in range(1, steps + 1):
        for k in range(1, 9):
            v = np.full((size[1], size[0]), 10 * s + k, np.uint8)
            v[0, 0] = 255
            v[0, 1] = 0
            Image.fromarray(v, "L").save(src / "Depth" / f"ep{day}" / f"depth_{s}_{k}.png")
            if rgb:
                (src / "RGB" / f"ep{day}").mkdir(parents=True, exist_ok=True)
                c = np.zeros((size[1], size[0], 3), np.uint8)
                c[..., 0] = 255  # pure red: luma 0.299 * 255 = 76.2
                Image.fromarray(c, "RGB").save(src / "RGB" / f"ep{day}" / f"image_{s}_{k}.png")


@pytest.mark.skipif(not (REAL / "action_history.dat").exists(), reason="the authors' histories are not here")
def test_real_histories_match_the_per_day_table() -> None:
    days = load_histories(REAL)
    assert len(days) == 14
    for h in days:
        steps, actions, succ, fail = FACTS[h.day]
        assert h.summary() == {"steps": steps, "actions": actions, "successes": succ, "failures": fail}, h.day
    assert sum(len(h.actions) for h in days) == 13_931
    warn = " ".join(w for h in days for w in h.warnings)
    assert "day 4: 2010 rewards for 2009 actions; dropped the last 1" in warn
    # Days 1-2 cycled wait, look, wave, handshake (FACTS.md); actions are 0-based after import.
    assert days[0].actions[:8] == [0, 1, 2, 3, 0, 1, 2, 3]


@pytest.mark.skipif(not (REAL / "action_history.dat").exists(), reason="the authors' histories are not here")
def test_import_real_histories_with_a_small_frame_tree(tmp_path: Path) -> None:
    src = tmp_path / "deephri"
    src.mkdir()
    for name in ("action_history.dat", "reward_history.dat"):
        (src / name).write_bytes((REAL / name).read_bytes())
    for d in (1, 2):
        write_frames(src, d, 4, rgb=(d == 2))
    report = import_deephri(src, tmp_path / "out.mcap", days=[1, 2], limit_steps=4)
    assert report["steps"] == 8 and report["per_day"]["1"]["modalities"] == ["depth"]
    r = InteractionLogReader(tmp_path / "out.mcap")
    recs = r.records()
    assert [x["action"] for x in recs[:4]] == [0, 1, 2, 3] and all(x["logged_only"] for x in recs)
    assert [(x["day"], x["step"]) for x in recs] == [(1, 0), (1, 1), (1, 2), (1, 3), (2, 0), (2, 1), (2, 2), (2, 3)]
    s = r.step(1)
    assert s.gray is None and s.depth.dtype == np.uint16
    # 8-bit v -> round(v * 4000 / 255) mm: step 2 frame 3 is v = 23 -> 361 mm; 255 -> 4000; 0 stays 0.
    assert s.depth[2, 5, 5] == 361 and s.depth[0, 0, 0] == 4000 and s.depth[0, 0, 1] == 0
    assert r.step(5).gray is not None and np.all(r.step(5).gray == 76)
    assert dataset_info(tmp_path / "out.mcap")["logged_only"] is True


def test_synthetic_histories_rewards_and_warnings(tmp_path: Path) -> None:
    src = tmp_path / "tree"
    src.mkdir()
    write_histories(src, {1: [4, 4, 4, 1, 2]}, {1: [50, -1, 2, 0, 7, 9]})
    write_frames(src, 1, 5)
    report = import_deephri(src, tmp_path / "a.mcap", days=[1], failure_penalty=0.5)
    recs = InteractionLogReader(tmp_path / "a.mcap").records()
    assert [x["reward"] for x in recs] == [1.0, -0.5, 0.0, 0.0, 0.0]
    assert [x["handshake"] for x in recs] == ["success", "failure", None, None, None]
    assert [x["extra"]["touch"] for x in recs] == [50, -1, 2, 0, 7]
    assert report["warnings"] == [
        "day 1: 6 rewards for 5 actions; dropped the last 1 (value 9)",
        "day 1: 1 touch reading(s) on steps that were not handshakes, not counted as rewards (steps 5)"]


def test_mismatches_are_reported_precisely(tmp_path: Path) -> None:
    src = tmp_path / "tree"
    src.mkdir()
    write_histories(src, {1: [1, 2, 3], 2: [1]}, {1: [0, 0, 0], 2: [0]})
    write_frames(src, 1, 3)
    (src / "Depth" / "ep1" / "depth_2_5.png").unlink()
    (src / "Depth" / "ep1" / "depth_3_1.png").unlink()
    with pytest.raises(DataError, match=r"Depth/ep1/depth_2_5.png: missing \(day 1, step 2, frame 5\) "
                                        r"\(and 1 more missing frames\)"):
        import_deephri(src, tmp_path / "a.mcap", days=[1])
    assert not (tmp_path / "a.mcap").exists() and not (tmp_path / "a.mcap.partial").exists()
    report = import_deephri(src, tmp_path / "b.mcap", days=[1], limit_steps=1)  # step 1 is whole
    assert report["steps"] == 1 and report["warnings"] == [
        "Depth/ep1: frames of 2 step(s) beyond the 1 imported steps ignored"]
    with pytest.raises(DataError, match=r"Depth/ep2: no such folder \(needed for day 2\)"):
        import_deephri(src, tmp_path / "c.mcap", days=[2])
    write_frames(src, 2, 1, size=(640, 480))
    with pytest.raises(DataError, match=r"Depth/ep2/depth_1_1.png: 640x480, expected 320x240"):
        import_deephri(src, tmp_path / "c.mcap", days=[2])
    (src / "Depth" / "ep2" / "depth_1_1.png").write_bytes(b"\x89PNG broken")
    with pytest.raises(DataError, match=r"depth_1_1.png: not a readable PNG"):
        import_deephri(src, tmp_path / "c.mcap", days=[2])
    assert not (tmp_path / "c.mcap").exists()


def test_bad_history_files(tmp_path: Path) -> None:
    src = tmp_path / "tree"
    src.mkdir()
    with pytest.raises(UserError, match="action_history.dat: missing"):
        load_histories(src)
    write_histories(src, {1: [5]}, {1: [0]})
    with pytest.raises(DataError, match="day 1 step 1: action 5 is not one of 1..4"):
        load_histories(src)
    (src / "action_history.dat").write_bytes(t7_table([[1]] * 14)[:-3])
    with pytest.raises(DataError, match="not a readable Torch7 file"):
        load_histories(src)
    (src / "action_history.dat").write_bytes(struct.pack("<ii", 6, 1) + b"\0" * 16)
    with pytest.raises(DataError, match="unsupported object type 6"):
        torch7.load(src / "action_history.dat")


def test_torch7_tensors_and_back_references(tmp_path: Path) -> None:
    # {1: t, 2: t} where t is a 2x3 torch.DoubleTensor over storage 1..6 (Torch7's version-1 records).
    def s(x: str) -> bytes:
        return struct.pack("<i", len(x)) + x.encode()

    tensor = (struct.pack("<ii", 4, 2) + s("V 1") + s("torch.DoubleTensor") + struct.pack("<i", 2)
              + struct.pack("<qq", 2, 3) + struct.pack("<qq", 3, 1) + struct.pack("<q", 1)
              + struct.pack("<ii", 4, 3) + s("V 1") + s("torch.DoubleStorage") + struct.pack("<q", 6)
              + struct.pack("<6d", 1, 2, 3, 4, 5, 6))
    data = (struct.pack("<iii", 3, 1, 2) + struct.pack("<id", 1, 1.0) + tensor + struct.pack("<id", 1, 2.0)
            + struct.pack("<ii", 4, 2))
    (tmp_path / "t.dat").write_bytes(data)
    obj = torch7.load(tmp_path / "t.dat")
    assert obj[1.0].tolist() == [[1, 2, 3], [4, 5, 6]] and obj[2.0] is obj[1.0]


def test_parse_days() -> None:
    assert parse_days("1,2") == [1, 2] and parse_days("1-3") == [1, 2, 3] and parse_days("4, 1-2") == [1, 2, 4]
    assert parse_days(None) is None and parse_days("") is None
    for bad in ("0", "3-1", "15", "a"):
        with pytest.raises(UserError, match="--days"):
            parse_days(bad)


def test_cli_errors_are_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from mdarqn_cli.cli.main import main

    with pytest.raises(SystemExit) as e:
        main(["dataset", "import-deephri", str(tmp_path / "nowhere"), str(tmp_path / "x.mcap")])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and "no such folder" in err
    (tmp_path / "junk.mcap").write_bytes(b"junk")
    with pytest.raises(SystemExit) as e:
        main(["dataset", "info", str(tmp_path / "junk.mcap")])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.strip() == f"error: {tmp_path / 'junk.mcap'}: not an MCAP file (bad magic)"
