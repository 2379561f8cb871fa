"""The Ray backend for real (DESIGN.md section 7): a local Ray, a tiny member whose worker process is
SIGKILLed in its first attempt, retried by Ray, and resumed from its campaign's checkpoint.

Ray workers import a frozen copy of the package (PYTHONPATH, set before `ray.init` so the workers inherit
it): a campaign refuses to resume under changed code, and the tree may be edited while the test runs.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from mdarqn_cli.sweep import load_spec, run_sweep  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "experiments" / "sweeps" / "smoke.yaml"


def test_ray_retries_a_member_whose_worker_is_killed(tmp_path, monkeypatch):
    snap = tmp_path / "pkg"
    shutil.copytree(ROOT / "mdarqn_cli", snap / "mdarqn_cli", ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setenv("PYTHONPATH", str(snap))
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    monkeypatch.setenv("MDARQN_SWEEP_TEST_KILL", "mdarqn-aug:3")
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out"
    spec = load_spec(SMOKE, out)
    ray.init(num_cpus=2, include_dashboard=False)
    try:
        result = run_sweep(spec, backend="ray", members=["mdarqn-aug"], retries=1)
    finally:
        ray.shutdown()

    assert result.ok, result.rows
    (row,) = result.rows
    assert row["name"] == "mdarqn-aug" and row["attempts"] == 2 and row["days_done"] == 1
    aug = out / "mdarqn-aug"
    assert (out / "logs" / "mdarqn-aug.killed").is_file()
    for stage in ("collect", "augment", "learn", "update_target", "evaluate"):
        assert (aug / "day_01" / stage / "DONE.json").is_file()
    ev = [json.loads(line) for line in (aug / "events.jsonl").read_text().splitlines()]
    assert sum(e["event"] == "stage_started" and e["stage"] == "collect" for e in ev) == 2
    assert json.loads((aug / "day_01" / "collect" / "summary.json").read_text())["steps"] == 4
    sweep_ev = [json.loads(line) for line in (out / "sweep_events.jsonl").read_text().splitlines()]
    pids = [e["pid"] for e in sweep_ev if e["event"] == "member_attempt"]
    assert len(pids) == 2 and pids[0] != pids[1]  # the retry ran in a fresh worker process
    assert not (out / "mdarqn").exists()  # --member ran only the member asked for


def test_unreachable_address_is_one_user_error_and_writes_nothing(tmp_path):
    from mdarqn_cli.errors import UserError

    spec = load_spec(SMOKE, tmp_path / "out")
    with pytest.raises(UserError, match=r"--address 127.0.0.1:1: no Ray cluster answers there"):
        run_sweep(spec, backend="ray", address="127.0.0.1:1")
    assert not (tmp_path / "out").exists()
