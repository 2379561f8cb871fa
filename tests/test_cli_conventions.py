"""The same conventions on every long command (issue 13): `--quiet` prints JSON lines only; a figure that was
not measured says so; the status tables fit an 80-column terminal, with the detail behind `--wide`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SMOKE_SWEEP = ROOT / "experiments" / "sweeps" / "smoke.yaml"


def mdarqn(*args: str, cwd: Path, columns: int | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "egl",
           "PYTHONPATH": os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    env.pop("MDARQN_RUN", None)
    env.pop("COLUMNS", None)
    if columns:
        env["COLUMNS"] = str(columns)
    return subprocess.run([sys.executable, "-m", "mdarqn_cli", *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=600)


def json_lines(r: subprocess.CompletedProcess) -> list[dict]:
    """stdout of a --quiet command: every line one JSON object, and at least one."""
    assert r.returncode == 0, r.stderr[-3000:]
    lines = r.stdout.splitlines()
    assert lines, r.stderr[-2000:]
    return [json.loads(line) for line in lines]


def fits(text: str, width: int = 80) -> None:
    long = [line for line in text.splitlines() if len(line) > width]
    assert not long, "\n".join(long)


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """One member of the smoke sweep, run with --quiet (the local backend)."""
    here = tmp_path_factory.mktemp("sweep")
    r = mdarqn("sweep", str(SMOKE_SWEEP), "--out", str(here / "out"), "--member", "mdarqn-aug", "--quiet", cwd=here)
    return here, r


def test_sweep_quiet_prints_json_lines(swept):
    here, r = swept
    lines = json_lines(r)
    assert lines[0] == {**lines[0], "event": "member_finished", "member": "mdarqn-aug", "attempt": 1,
                        "status": "done"}
    last = lines[-1]
    assert last["event"] == "sweep_finished" and last["ok"] is True and last["failed"] == []
    assert [m["name"] for m in last["members"]] == ["mdarqn-aug"] and last["members"][0]["days_done"] == 1
    attempt = [json.loads(x) for x in (here / "out" / "sweep_events.jsonl").read_text().splitlines()
               if json.loads(x)["event"] == "member_attempt"]
    assert attempt and attempt[0]["host"]  # where each member ran


def test_eval_quiet_prints_json_lines(swept):
    here, _ = swept
    (line,) = json_lines(mdarqn("eval", "--day", "1", "--run", str(here / "out" / "mdarqn-aug"), "--quiet", cwd=here))
    assert line["day"] == 1 and 0.0 <= line["accuracy"] <= 1.0


def test_env_calibrate_and_probe_quiet_print_json_lines(tmp_path):
    (cal,) = json_lines(mdarqn("env", "calibrate", "--steps", "4", "--ceiling-steps", "0", "--quiet", cwd=tmp_path))
    assert {"cyclic", "oracle", "always_handshake", "labels"} <= set(cal)
    (probe,) = json_lines(mdarqn("env", "probe", "--steps", "32", "--test-steps", "2", "--epochs", "1", "--shift", "3",
                                 "--target", "acceptable", "--input-norm", "--quiet", cwd=tmp_path))
    assert 0.0 <= probe["accuracy"] <= 1.0 and probe["train_steps"] >= 32 and probe["shift_px"] == 3
    assert probe["target"] == "acceptable" and probe["input_norm"] is True
    assert probe["model"] == "mdarqn" and probe["attention"] is True
    assert all(0.0 <= x["attention_entropy"] <= 3.8919 for x in probe["per_stream"].values())  # ln 49: uniform
    fit = probe["train_fit"]  # fewer training steps than FIT_STEPS: all of them are scored
    assert fit["steps"] == probe["train_steps"] and set(fit["per_stream"]) == {"gray", "depth"}
    assert 0.0 <= fit["accuracy"] <= 1.0 and fit["verdict"]
    assert sum(x["steps"] for x in fit["per_rule"].values()) == fit["steps"]
    assert probe["targets"]["met"] == (not probe["targets"]["missed"])


def test_status_tables_fit_80_columns(swept):
    here, _ = swept
    run = here / "out" / "mdarqn-aug"
    r = mdarqn("campaign", "status", "--run", str(run), cwd=here, columns=80)
    assert r.returncode == 0, r.stderr
    fits(r.stdout)
    assert "…" not in r.stdout  # nothing truncated
    assert "CALUE" in r.stdout and "stages CALUE: C collect, A augment, L learn" in r.stdout
    (summary,) = [x for x in r.stdout.splitlines() if x.startswith("summary: ")]
    wide = mdarqn("campaign", "status", "--run", str(run), "--wide", cwd=here, columns=80)
    assert wide.returncode == 0 and "update_target" in wide.stdout and "done" in wide.stdout
    piped = mdarqn("campaign", "status", "--run", str(run), cwd=here)  # no terminal, no $COLUMNS: one line
    (line,) = [x for x in piped.stdout.splitlines() if x.startswith("summary: ")]
    assert "paper MDARQN(Aug)" in line and line.startswith(summary.rstrip(" |"))

    st = mdarqn("sweep", "status", str(SMOKE_SWEEP), "--out", str(here / "out"), cwd=here, columns=80)
    assert st.returncode == 0, st.stderr
    fits(st.stdout)
    assert "mdarqn-aug" in st.stdout and "1/1" in st.stdout and "days: # done" in st.stdout
    t1 = mdarqn("sweep", "status", "table1", "--out", str(here / "t1"), cwd=here, columns=80)
    assert t1.returncode == 0, t1.stderr
    fits(t1.stdout)
    assert "--------------" in t1.stdout  # 14 days, one character each
    assert not (here / "t1").exists()


def test_letters_and_day_characters():
    from mdarqn_cli.cli.campaign import stage_letters
    from mdarqn_cli.cli.sweep import day_chars

    st = {"collect": "done", "augment": "done", "learn": "partial", "update_target": "failed", "evaluate": "pending"}
    assert stage_letters({k: {"state": v} for k, v in st.items()}) == "CAl!-"
    assert day_chars(["done", "learn", "FAILED:collect", "-"]) == "#l!-"


def test_bench_figures_against_an_unmeasured_peak_say_so():
    from mdarqn_cli.bench.peak import MIN_PEAK_SECONDS, peak_measured
    from mdarqn_cli.bench.run import mark_mfu, mfu_figure, peak_figure

    assert not peak_measured(MIN_PEAK_SECONDS / 10)  # timed too briefly
    assert peak_measured(MIN_PEAK_SECONDS, 50.0, 100.0)
    assert not peak_measured(1.0, 600.0, 100.0)  # the learner beats the "peak": it was not the peak
    peaks = {"cpu": {"n": 256, "fp32_gflops": 2.0, "fp32_seconds": 0.02, "fp32_measured": True,
                     "bf16_gflops": 200.0, "bf16_seconds": 0.0001, "bf16_measured": False}}
    rows = [{"device": "cpu", "precision": "fp32", "reference": False, "gflops": 1.0, "mfu": 0.5},
            {"device": "cpu", "precision": "fp32", "reference": True, "gflops": 14.0, "mfu": 7.0},
            {"device": "cpu", "precision": "bf16", "reference": False, "gflops": 1.0, "mfu": 0.005}]
    mark_mfu(rows, peaks)
    assert [r["mfu_measured"] for r in rows] == [True, False, False]
    assert [mfu_figure(r) for r in rows] == ["50.0%", "not measured", "not measured"]
    assert peak_figure(peaks["cpu"], "fp32") == "2 GFLOP/s"
    assert peak_figure(peaks["cpu"], "bf16") == "not measured (timed 0.10 ms)"


def test_summary_wraps_only_for_a_known_width():
    from rich.console import Console

    from mdarqn_cli.cli.campaign import fit_line

    line = " | ".join(f"part {i} " + "x" * 20 for i in range(6))
    narrow = Console(width=60, force_terminal=True)
    wrapped = fit_line(line, narrow).splitlines()
    assert len(wrapped) > 1 and all(len(x) <= 60 for x in wrapped)
    assert " ".join(x.strip() for x in wrapped) == line
