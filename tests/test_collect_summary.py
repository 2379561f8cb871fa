"""A collection day's summary (protocol/stages/collect.summarize) counted by hand from a real MCAP log."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from mdarqn_cli.constants import HANDSHAKE, LOOK, WAIT, WAVE
from mdarqn_cli.data.logs import InteractionLogWriter
from mdarqn_cli.protocol.stages.collect import summarize


def record(step: int, action: int, acceptable: list[int] | None, handshake: str | None) -> dict:
    reward = 1.0 if handshake == "success" else (-1.0 if handshake == "failure" else 0.0)
    rec = {"day": 1, "step": step, "episode": 0, "action": action, "greedy": step % 2 == 0, "reward": reward,
           "epsilon": 1.0, "q_fused": [0.0] * 4, "q": {"gray": [0.0] * 4, "depth": [0.0] * 4},
           "attention_mark": None, "robot_pose": {"yaw": 0.0, "pitch": 0.15}, "handshake": handshake,
           "rewards": [0.0, 0.0, 0.0, reward], "logged_only": False}
    if acceptable is not None:
        rec["oracle"] = {"acceptable": acceptable, "best": acceptable[-1]}
    return rec


def write(path: Path, recs: list[dict]) -> None:
    frames = np.zeros((8, 240, 320), np.uint8), np.full((8, 240, 320), 1500, np.uint16)
    with InteractionLogWriter(path, {"campaign": "t", "seed": "0"}) as w:
        for r in recs:
            w.write_step(r, *frames)


def test_hands_in_view_counts_the_steps_labelled_hand_held_out(tmp_path: Path) -> None:
    s = [HANDSHAKE]
    recs = [record(0, HANDSHAKE, s, "success"),        # held out, offered, taken
            record(1, HANDSHAKE, s, "failure"),        # held out, offered, refused
            record(2, WAVE, s, None),                  # held out, not offered
            record(3, HANDSHAKE, [LOOK, WAVE], "success"),  # taken by someone not showing a hand: not counted
            record(4, WAIT, [WAIT], None),
            record(5, HANDSHAKE, [WAIT, LOOK], "failure")]
    write(tmp_path / "a.mcap", recs)
    out = summarize(tmp_path / "a.mcap")
    assert out["hands_in_view"] == {"steps": 3, "offered": 2, "taken": 1}
    assert out["steps"] == 6 and out["actions"] == [1, 0, 1, 4]
    assert out["handshake_success"] == 2 and out["handshake_failure"] == 2
    assert out["greedy_share"] == 0.5


def test_a_log_without_labels_has_no_hands_in_view(tmp_path: Path) -> None:
    write(tmp_path / "b.mcap", [record(0, HANDSHAKE, None, "success"), record(1, WAIT, None, None)])
    assert summarize(tmp_path / "b.mcap")["hands_in_view"] is None
