"""The stage contract of DESIGN.md section 3, on a small stage defined here and run by the real engine."""

from __future__ import annotations

import json
import types

import pytest

from mdarqn_cli.config import from_dict
from mdarqn_cli.errors import UserError
from mdarqn_cli.protocol.engine import StageMismatch, read_done, run_stage, stage_state
from mdarqn_cli.protocol.events import read_events
from mdarqn_cli.protocol.fingerprint import fingerprint
from mdarqn_cli.protocol.rundir import RunDir


def make_stage(name: str, upstream: str | None = None, fail: bool = False):
    def run(ctx):
        seen = {"partial_is_work": ctx.work.name == f"{name}.partial", "final_exists": ctx.run.stage_dir(
            ctx.day, name).exists()}
        (ctx.work / "out.txt").write_text(f"{name} day {ctx.day} lr {ctx.cfg.learn.lr}")
        if fail:
            raise RuntimeError("boom")
        return seen

    return types.SimpleNamespace(
        NAME=name, FORMAT=1, run=run,
        config_slice=lambda cfg, day: {"lr": cfg.learn.lr},
        inputs=lambda day, cfg: {"up": (day, upstream)} if upstream else {})


@pytest.fixture
def run_dir(tmp_path):
    return RunDir(tmp_path)


def test_publish_and_done(run_dir):
    cfg = from_dict({})
    mod = make_stage("collect")
    ran, done = run_stage(run_dir, cfg, mod, 1)
    assert ran and done["metrics"] == {"partial_is_work": True, "final_exists": False}
    final = run_dir.stage_dir(1, "collect")
    assert (final / "out.txt").read_text() == "collect day 1 lr 0.00025"
    assert not run_dir.partial_dir(1, "collect").exists()
    # the fingerprint is the hash of (stage, day, format, slice, inputs) as DESIGN says
    assert done["fingerprint"] == fingerprint("collect", 1, 1, {"lr": 0.00025}, {})
    assert read_done(final)["outputs"] == {"out.txt": done["outputs"]["out.txt"]}
    ran, _ = run_stage(run_dir, cfg, mod, 1)
    assert not ran  # done stays done
    kinds = [e["event"] for e in read_events(run_dir.root)]
    assert kinds == ["stage_started", "stage_finished"]


def test_mismatch_is_an_error_naming_the_change(run_dir):
    run_stage(run_dir, from_dict({}), make_stage("collect"), 1)
    with pytest.raises(StageMismatch, match=r"lr: 0.00025 -> 0.001"):
        run_stage(run_dir, from_dict({"learn": {"lr": 0.001}}), make_stage("collect"), 1)


def test_input_not_done_names_the_command(run_dir):
    with pytest.raises(UserError, match=r"needs day 2's collect, which is not done: run `mdarqn day run --day 2"):
        run_stage(run_dir, from_dict({}), make_stage("augment", upstream="collect"), 2)


def test_input_fingerprints_chain(run_dir):
    cfg = from_dict({})
    _, up = run_stage(run_dir, cfg, make_stage("collect"), 1)
    _, down = run_stage(run_dir, cfg, make_stage("augment", upstream="collect"), 1)
    assert down["inputs"] == {"up": up["fingerprint"]}


def test_failure_leaves_partial_and_an_event(run_dir):
    with pytest.raises(RuntimeError):
        run_stage(run_dir, from_dict({}), make_stage("collect", fail=True), 1)
    assert stage_state(run_dir, 1, "collect") == "partial"
    assert not run_dir.stage_dir(1, "collect").exists()
    assert read_events(run_dir.root)[-1]["event"] == "stage_failed"
    assert "boom" in read_events(run_dir.root)[-1]["error"]
    ran, done = run_stage(run_dir, from_dict({}), make_stage("collect"), 1)  # a rerun finishes it
    assert ran and stage_state(run_dir, 1, "collect") == "done"


def test_published_without_done_is_taken_back(run_dir):
    """A kill between the rename and DONE.json (or a DONE.json write that failed, leaving its temp file): the
    stage is not done; a rerun redoes it from nothing, so no stale file is published as an output."""
    final = run_dir.stage_dir(1, "collect")
    final.mkdir(parents=True)
    (final / "stale.txt").write_text("x")
    (final / ".DONE.json.tmp").write_text("{")
    assert stage_state(run_dir, 1, "collect") == "partial"
    ran, done = run_stage(run_dir, from_dict({}), make_stage("collect"), 1)
    assert ran and json.loads((final / "DONE.json").read_text())["fingerprint"] == done["fingerprint"]
    assert sorted(p.name for p in final.iterdir()) == ["DONE.json", "out.txt"]
    assert list(done["outputs"]) == ["out.txt"]
    (ev,) = [e for e in read_events(run_dir.root) if e["event"] == "published_without_done_discarded"]
    assert ev["files"] == [".DONE.json.tmp", "stale.txt"]


def test_temp_files_are_never_published_and_outputs_are_fsynced(run_dir, monkeypatch):
    import os

    mod = make_stage("augment")
    inner = mod.run

    def run(ctx):
        (ctx.work / ".plan.npz.tmp").write_bytes(b"torn")  # an atomic write that was interrupted
        # safetensors' own NamedTempFile, as a kill inside save_file left it in CI (soak seed 1095109960)
        (ctx.work / ".tmp1oRzoj").write_bytes(b"torn")
        (ctx.work / "sub").mkdir()
        (ctx.work / "sub" / "a.bin").write_bytes(b"a")
        return inner(ctx)

    mod.run = run
    synced = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(os.readlink(f"/proc/self/fd/{fd}")), real(fd))[1])
    _, done = run_stage(run_dir, from_dict({}), mod, 1)
    assert sorted(done["outputs"]) == ["out.txt", "sub/a.bin"]
    final = run_dir.stage_dir(1, "augment")
    assert not (final / ".plan.npz.tmp").exists() and not (final / ".tmp1oRzoj").exists()
    partial = str(run_dir.partial_dir(1, "augment"))
    # every file and directory synced under its .partial name, before the rename; then the parent after it
    for p in (f"{partial}/out.txt", f"{partial}/sub/a.bin", f"{partial}/sub", partial):
        assert p in synced, (p, synced)
    assert synced.index(partial) < synced.index(str(final.parent))


def test_a_stage_without_checkpoints_starts_from_an_empty_partial(run_dir):
    partial = run_dir.partial_dir(1, "evaluate")
    partial.mkdir(parents=True)
    (partial / "attention").mkdir()
    (partial / "attention" / "old.png").write_bytes(b"torn")
    _, done = run_stage(run_dir, from_dict({}), make_stage("evaluate"), 1)
    assert list(done["outputs"]) == ["out.txt"]
    (ev,) = [e for e in read_events(run_dir.root) if e["event"] == "partial_discarded"]
    assert ev["stage"] == "evaluate" and ev["files"] == ["attention"]


def test_a_damaged_input_stops_the_stage_before_it_starts(run_dir):
    from mdarqn_cli.errors import DamagedArtifact, StageFailed

    cfg = from_dict({})
    run_stage(run_dir, cfg, make_stage("collect"), 1)
    (run_dir.stage_dir(1, "collect") / "out.txt").write_text("tampered")
    with pytest.raises(DamagedArtifact) as e:
        run_stage(run_dir, cfg, make_stage("augment", upstream="collect"), 1)
    assert isinstance(e.value, StageFailed)  # exit code 1: not the user's mistake
    assert str(e.value) == (f"{run_dir.stage_dir(1, 'collect')}/out.txt: damaged (sha256 differs from DONE.json), "
                            f"day 1 collect is needed by day 1 augment; recompute it with `mdarqn day run --day 1 "
                            f"--run {run_dir.root} --force`")
    assert not run_dir.partial_dir(1, "augment").exists()
    assert [e["event"] for e in read_events(run_dir.root)] == ["stage_started", "stage_finished"]


def test_an_unwritable_partial_is_one_line_naming_the_device(run_dir):
    """A real ENOSPC from inside a stage (a write to /dev/full, which is always full; the write error names no
    file, so the line names the file the stage wrote last). The tmpfs tests in test_faults fill a real disk."""
    import os
    import stat

    from mdarqn_cli.errors import WriteRefused

    if not (os.path.exists("/dev/full") and stat.S_ISCHR(os.stat("/dev/full").st_mode)):
        pytest.skip("no /dev/full character device here")  # never create a regular file in its place
    mod = make_stage("learn")

    def run(ctx):
        (ctx.work / "checkpoint.safetensors").write_bytes(b"x")
        with open("/dev/full", "wb") as f:
            f.write(b"x" * 10)
            f.flush()

    mod.run = run
    with pytest.raises(WriteRefused) as e:
        run_stage(run_dir, from_dict({}), mod, 1)
    where = run_dir.partial_dir(1, "learn") / "checkpoint.safetensors"
    assert str(e.value).startswith("no space left on ") and f" while writing {where}; free space and run " \
        f"`mdarqn campaign resume --run {run_dir.root}`" in str(e.value)
    assert read_events(run_dir.root)[-1]["event"] == "stage_failed"


def test_paths_cannot_escape(run_dir):
    assert run_dir.inside("day_01/collect") == run_dir.root / "day_01" / "collect"
    with pytest.raises(UserError, match="escapes the run directory"):
        run_dir.inside("../elsewhere")
    with pytest.raises(UserError):
        run_dir.inside("/etc/passwd")


def test_a_library_error_carrying_enospc_is_a_full_disk(tmp_path):
    """safetensors reports a full disk as its own error type with the OS error in the text (a real one here,
    on a 1 MiB tmpfs)."""
    import subprocess

    import torch
    from safetensors.torch import save_file

    from mdarqn_cli.errors import fault_line

    disk = tmp_path / "disk"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1M", "tmpfs", str(disk)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here (needs root and mount permission)")
    try:
        with pytest.raises(Exception) as e:  # noqa: B017 - the library's own error type, whatever it is called
            save_file({"w": torch.zeros(1_000_000)}, str(disk / "x.safetensors"))
        line = fault_line(e.value, writing=f"{disk}/x.safetensors", run="/work/run")
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)
    assert not isinstance(e.value, OSError)
    assert line == (f"no space left on tmpfs at {disk} while writing {disk}/x.safetensors; free space and run "
                    f"`mdarqn campaign resume --run /work/run`")
    assert fault_line(ValueError("a bug, not the disk")) is None
