"""A researcher's first hour (issue 14), as real `mdarqn` processes run from a folder outside the repository:
built-in experiments by name, the demo writing under ./runs/, progress lines in a log, the summary beside the
baselines, and the device checked at `campaign new` and moved with `campaign set-device`."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
BUILTIN = ROOT / "mdarqn_cli" / "experiments"


def pythonpath() -> str:
    """This checkout first, then whatever the caller put on the path (another typer, say)."""
    return os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])


def mdarqn(*args: str, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    e = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": pythonpath(), **(env or {})}
    e.pop("MDARQN_RUN", None)
    return subprocess.run([sys.executable, "-m", "mdarqn_cli", *args], capture_output=True, text=True, cwd=cwd,
                          env=e, timeout=600)


def one_error_line(r: subprocess.CompletedProcess) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in r.stderr, r.stderr
    return lines[0]


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """`mdarqn demo` from a folder with no experiments/, stderr a pipe (not a terminal), progress every tick."""
    here = tmp_path_factory.mktemp("elsewhere")
    (here / "tiny.yaml").write_text(f"base: {BUILTIN / 'smoke.yaml'}\ndays: 1\n")
    r = mdarqn("demo", "--config", "tiny.yaml", cwd=here, env={"MDARQN_PROGRESS_SECONDS": "0"})
    assert r.returncode == 0, r.stderr[-3000:]
    (run,) = (here / "runs").iterdir()
    return here, run, r


def test_builtin_experiments_by_name_from_any_folder(tmp_path):
    by_name = mdarqn("campaign", "new", "x", "--config", "paper", "--dry-run", cwd=tmp_path)
    by_path = mdarqn("campaign", "new", "x", "--config", str(BUILTIN / "paper.yaml"), "--dry-run", cwd=ROOT)
    assert by_name.returncode == 0 and by_name.stdout == by_path.stdout
    repo_spelling = mdarqn("campaign", "new", "x", "--config", "experiments/paper.yaml", "--dry-run", cwd=tmp_path)
    assert repo_spelling.stdout == by_path.stdout  # the README's old spelling, from a folder without experiments/
    quick = yaml.safe_load(mdarqn("campaign", "new", "x", "--config", "quick", "--dry-run", cwd=tmp_path).stdout)
    assert quick["collect"]["steps_per_day"] == [30]  # quick.yaml's own key, over its base paper.yaml
    mdqn = yaml.safe_load(mdarqn("campaign", "new", "x", "-c", "ablations/mdqn", "--dry-run", cwd=tmp_path).stdout)
    assert mdqn["agent"]["model"] == "mdqn"
    line = one_error_line(mdarqn("campaign", "new", "x", "--config", "papr", cwd=tmp_path))
    assert "papr: no such config file" in line and "did you mean 'paper'?" in line
    assert not (tmp_path / "runs").exists()
    st = mdarqn("sweep", "status", "table1", cwd=tmp_path)  # a built-in sweep by name: Table I, 9 members
    assert st.returncode == 0, st.stderr
    assert len(json.loads(mdarqn("sweep", "status", "table1", "--json", cwd=tmp_path).stdout)) == 9


def test_demo_runs_from_any_folder_under_dot_runs(demo):
    here, run, r = demo
    assert run.parent == here / "runs" and run.name.startswith("demo-")
    assert (run / "day_01" / "evaluate" / "DONE.json").is_file() and (run / "report" / "index.html").is_file()
    for row in ("Best constant action (", "Always wait (W)", "Visible-state ceiling", "Paper, Table I: MDARQN(Aug)"):
        assert row in r.stdout, r.stdout
    page = (run / "report" / "index.md").read_text()
    assert [x for x in page.splitlines() if x.startswith("## ")][0] == "## Summary"  # the page opens with it
    # the test set stage measured the ceiling on its own steps (issue 10): its figure, not "not measured"
    from mdarqn_cli.report.tables import fmt

    ceiling = json.loads((run / "testset" / "DONE.json").read_text())["metrics"]["ceiling"]
    row = next(x for x in page.splitlines() if x.startswith("| Visible-state ceiling of the world |"))
    cells = [x.strip() for x in row.strip("|").split("|")]
    assert cells[1:4] == [fmt(ceiling[k]) for k in ("accuracy", "tpr", "fpr")]
    assert cells[4] == "not measured"  # a ceiling of the live handshake ratio is not measured
    assert "W/L/H/S" in page and "W/L/Wv/H" not in page
    # the newcomer's verdict, against the best constant action counted here from the test set's labels
    from mdarqn_cli.data.logs import InteractionLogReader

    records = InteractionLogReader(run / "testset" / "testset.mcap").records()
    labels = [set(rec["oracle"]["acceptable"]) for rec in records]
    best = max(sum(a in s for s in labels) / len(labels) for a in range(4))
    acc = json.loads((run / "day_01" / "evaluate" / "metrics.json").read_text())["test"]["fused"]["accuracy"]
    (verdict,) = [x for x in r.stdout.splitlines() if x.startswith(("Learned: ", "Not learned at this scale: "))]
    assert f"day 1's accuracy {acc:.3f} is {acc - best:+.3f} against the best constant action" in verdict
    assert verdict.startswith("Learned: ") == (acc - best >= 0.1)
    assert verdict in page  # the report's summary says the same


def test_progress_lines_in_a_log(demo):
    _, _, r = demo
    err = r.stderr.splitlines()
    for stage in ("collect", "augment", "learn", "update_target", "evaluate"):
        assert sum(line.startswith(f"day 1 {stage}: done in ") for line in err) == 1, r.stderr
    assert sum(line.startswith("test set: done in ") for line in err) == 1
    ticks = [line for line in err if re.fullmatch(r"day 1 learn: \d+/4 \(\d+%\), [\d.]+/s, ETA \S+", line)]
    assert ticks, r.stderr  # the smoke learn day has 4 updates: a line after each but the last
    assert "\x1b[" not in r.stderr  # no terminal control codes in a log


def test_status_prints_the_summary_with_baselines_from_the_test_set(demo, tmp_path):
    here, run, _ = demo
    from mdarqn_cli.data.logs import InteractionLogReader

    records = InteractionLogReader(run / "testset" / "testset.mcap").records()
    labels = [set(rec["oracle"]["acceptable"]) for rec in records]
    wait_acc = sum(0 in s for s in labels) / len(labels)
    best = max(sum(a in s for s in labels) / len(labels) for a in range(4))
    metrics = json.loads((run / "day_01" / "evaluate" / "metrics.json").read_text())["test"]["fused"]
    r = mdarqn("campaign", "status", "--run", str(run), cwd=here)
    assert r.returncode == 0, r.stderr
    (line,) = [x for x in r.stdout.splitlines() if x.startswith("summary: ")]
    assert f"day 1: accuracy {metrics['accuracy']:.3f}" in line
    assert f"always-wait accuracy {wait_acc:.3f}" in line
    assert re.search(rf"best constant \(\w \w+\) accuracy {best:.3f}", line), line
    measured = json.loads((run / "testset" / "DONE.json").read_text())["metrics"]["ceiling"]
    assert f"ceiling accuracy {measured['accuracy']:.3f}" in line  # the test set stage measured it (issue 10)
    assert "paper MDARQN(Aug): accuracy 0.952, TPR 0.905, FPR 0.0315" in line
    # where the test set stage measured the world's ceiling, it is read, not made up
    copy = tmp_path / "copy"
    shutil.copytree(run, copy, symlinks=True)
    done = json.loads((copy / "testset" / "DONE.json").read_text())
    done["metrics"]["ceiling"] = {"accuracy": 0.875, "tpr": 0.75, "fpr": 0.125}
    (copy / "testset" / "DONE.json").write_text(json.dumps(done))
    r = mdarqn("campaign", "status", "--run", str(copy), cwd=here)
    assert "ceiling accuracy 0.875" in r.stdout, r.stdout


def frozen_elsewhere(run: Path, device: str) -> None:
    """Make `run` what `campaign new --device DEVICE` writes on a machine that has it: the device and the config
    fingerprint frozen with it (a hand edit without the fingerprint is refused on open, issue 12)."""
    from mdarqn_cli.protocol.campaign import config_fingerprint

    frozen = yaml.safe_load((run / "campaign.yaml").read_text())
    frozen["config"]["device"] = device
    if "config_fingerprint" in frozen:
        frozen["config_fingerprint"] = config_fingerprint(frozen["config"])
    (run / "campaign.yaml").write_text(yaml.safe_dump(frozen))


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="this torch has CUDA")
def test_cuda_refused_at_new_and_moved_with_set_device(demo, tmp_path):
    line = one_error_line(mdarqn("campaign", "new", "c", "--config", "smoke", "--device", "cuda", cwd=tmp_path))
    assert "no usable CUDA" in line and "--index-url https://download.pytorch.org/whl/" in line
    assert not (tmp_path / "runs").exists()
    # a campaign frozen on a machine with CUDA, opened here
    assert mdarqn("campaign", "new", "c", "--config", "smoke", cwd=tmp_path).returncode == 0
    run = tmp_path / "runs" / "c"
    frozen_elsewhere(run, "cuda")
    (run / "day_01" / "collect.partial").mkdir(parents=True)  # work in progress made on the other device
    line = one_error_line(mdarqn("campaign", "run", "--run", str(run), cwd=tmp_path))
    assert f"campaign set-device --run {run} cpu" in line
    r = mdarqn("campaign", "set-device", "--run", str(run), "cpu", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert yaml.safe_load((run / "campaign.yaml").read_text())["config"]["device"] == "cpu"
    assert not (run / "day_01" / "collect.partial").exists()
    ev = [json.loads(x) for x in (run / "events.jsonl").read_text().splitlines()][-1]
    assert (ev["event"], ev["old"], ev["new"]) == ("device_changed", "cuda", "cpu")
    assert ev["discarded_partial"] == ["day_01/collect.partial"]
    # a campaign with stages done on one device is not moved silently: their fingerprints hold the device
    _, demo_run, _ = demo
    before = (demo_run / "campaign.yaml").read_text()
    line = one_error_line(mdarqn("campaign", "set-device", "--run", str(demo_run), "cuda:0", cwd=tmp_path))
    assert "no usable CUDA" in line and (demo_run / "campaign.yaml").read_text() == before


def test_set_device_refuses_done_stages_unless_discarded(demo, tmp_path):
    """A campaign whose day 1 was done on cuda (elsewhere) is moved to cpu here: its done stages' fingerprints
    hold the device, so the move is refused in one line, and --discard removes those days and says so."""
    here, run, _ = demo
    copy = tmp_path / "gpu-made"
    shutil.copytree(run, copy, symlinks=True)
    frozen_elsewhere(copy, "cuda")
    line = one_error_line(mdarqn("campaign", "set-device", "--run", str(copy), "cpu", cwd=here))
    assert "days 1..1 have stages done on cuda" in line and "--discard" in line
    assert (copy / "day_01" / "learn" / "DONE.json").is_file()
    r = mdarqn("campaign", "set-device", "--run", str(copy), "cpu", "--discard", cwd=here)
    assert r.returncode == 0, r.stderr
    assert not (copy / "day_01").exists() and (copy / "testset" / "DONE.json").is_file()  # no device in its slice
    ev = [json.loads(x) for x in (copy / "events.jsonl").read_text().splitlines()][-1]
    assert (ev["event"], ev["new"], ev["discarded_days"]) == ("device_changed", "cpu", [1])
