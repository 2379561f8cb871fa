"""What an interaction log holds (DESIGN.md section 5): topics, encodings, log times, the step schema.

Per step: 8 frames of each present modality on ``/camera/gray`` (``foxglove.RawImage`` mono8) and
``/camera/depth`` (16UC1 millimetres, little-endian), then the step's record on ``/rl/step`` (JSON with
the JSON schema `STEP_SCHEMA`). The campaign's metadata is an MCAP metadata record named ``campaign``.

Determinism: no wall clock is written anywhere. Frame k (0..7) of step s on day d is logged at
``(d * 86400 + (8 s + k) / 10)`` seconds (10 frames/s, paper V-A); the record at its last frame's time.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mdarqn_cli.constants import FRAMES, HEIGHT, MODALITIES, N_ACTIONS, WIDTH
from mdarqn_cli.errors import DataError

TOPICS = {"gray": "/camera/gray", "depth": "/camera/depth"}
STEP_TOPIC = "/rl/step"
METADATA_NAME = "campaign"
#: A complete log ends with every step record in one attachment, so that opening it reads no chunk.
STEPS_ATTACHMENT = "mdarqn/steps.jsonl"
CHUNK_SIZE = 1024 * 1024
FRAME_NS = 100_000_000  # 10 frames/s
DAY_NS = 86_400 * 1_000_000_000
MAX_STEPS_PER_DAY = DAY_NS // (FRAMES * FRAME_NS)
#: Per modality: the RawImage encoding and the numpy dtype of its pixels.
ENCODING = {"gray": ("mono8", np.dtype(np.uint8)), "depth": ("16UC1", np.dtype("<u2"))}
CAMERA_FRAME_ID = "head_camera"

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


def check_frames(frames: np.ndarray | None, modality: str) -> np.ndarray | None:
    """One step's frames of a modality as the log stores them (C order, little-endian), or None."""
    if frames is None:
        return None
    want = ENCODING[modality][1]
    if not isinstance(frames, np.ndarray) or frames.shape != (FRAMES, HEIGHT, WIDTH) \
            or frames.dtype.kind != want.kind or frames.dtype.itemsize != want.itemsize:
        got = f"{getattr(frames, 'dtype', type(frames).__name__)} {getattr(frames, 'shape', '')}"
        raise DataError(f"{modality} frames must be {want.name} [{FRAMES},{HEIGHT},{WIDTH}], got {got}")
    return np.ascontiguousarray(frames, dtype=want)
