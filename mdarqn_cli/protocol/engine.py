"""The stage engine: the stage contract of DESIGN.md section 3.

A stage reads only its declared inputs (the frozen config and upstream stages' published outputs) and
writes only its own directory. It works in `<stage>.partial/` (where in-stage checkpoints live, so a
resume continues), is published by an atomic rename, and is *done* iff `DONE.json` (written last) exists
and its fingerprint matches; a mismatch is an error naming what changed, never a silent re-run or skip.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from mdarqn_cli.config import CampaignConfig
from mdarqn_cli.errors import DamagedArtifact, UserError, WriteRefused, fault_line
from mdarqn_cli.protocol.atomic import fsync_dir, write_json
from mdarqn_cli.protocol.crashpoints import crash_point
from mdarqn_cli.protocol.events import append_event
from mdarqn_cli.protocol.fingerprint import describe_difference, file_sha256, fingerprint
from mdarqn_cli.protocol.rundir import RunDir

DONE = "DONE.json"
#: Stages that continue from a checkpoint in their `.partial/`; the others start from an empty one.
RESUMES_IN_STAGE = frozenset({"collect", "learn"})


class StageModule(Protocol):
    """What each module of `protocol/stages/` provides."""

    NAME: str
    FORMAT: int

    def config_slice(self, cfg: CampaignConfig, day: int) -> dict[str, Any]: ...
    def inputs(self, day: int, cfg: CampaignConfig) -> dict[str, tuple[int, str]]: ...
    def run(self, ctx: StageContext) -> dict[str, Any]: ...


@dataclass
class StageContext:
    """What a running stage may see: its config, its inputs' directories, its work directory."""

    run: RunDir
    cfg: CampaignConfig
    day: int
    stage: str
    work: Path
    input_dirs: dict[str, Path]
    progress: Callable[..., Any] = field(default=lambda *a, **k: _NullProgress())
    quiet: bool = False

    def input(self, name: str) -> Path:
        return self.input_dirs[name]


class _NullProgress:
    def __enter__(self) -> _NullProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def advance(self, n: int = 1) -> None:
        return None


class StageMismatch(UserError):
    """A published stage whose fingerprint no longer matches what the campaign would compute."""


def read_done(stage_dir: Path) -> dict[str, Any] | None:
    p = stage_dir / DONE
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text())
    except ValueError:
        return None


def expected(run: RunDir, cfg: CampaignConfig, mod: StageModule, day: int) -> tuple[str, dict, dict[str, str]]:
    """The fingerprint a stage must have, its config slice, and its inputs' fingerprints.

    Raises UserError naming the command to run when an input is not done yet.
    """
    inputs: dict[str, str] = {}
    for name, (d, s) in mod.inputs(day, cfg).items():
        done = read_done(run.stage_dir(d, s))
        if done is None:
            where = "the test set" if s == "testset" else f"day {d}'s {s}"
            raise UserError(f"day {day} {mod.NAME} needs {where}, which is not done: "
                            f"run `mdarqn day run --day {max(d, 1)} --run {run.root}`")
        inputs[name] = done["fingerprint"]
    sl = mod.config_slice(cfg, day)
    return fingerprint(mod.NAME, day, mod.FORMAT, sl, inputs), sl, inputs


def run_stage(run: RunDir, cfg: CampaignConfig, mod: StageModule, day: int, *,
              progress: Callable[..., Any] | None = None, quiet: bool = False) -> tuple[bool, dict[str, Any]]:
    """Run one stage unless it is done; returns (ran, DONE record). The caller holds the lock."""
    fp, sl, inputs = expected(run, cfg, mod, day)
    final, partial = run.stage_dir(day, mod.NAME), run.partial_dir(day, mod.NAME)
    done = read_done(final)
    if done is not None:
        if done["fingerprint"] == fp:
            return False, done
        changes = describe_difference(done.get("config", {}), sl) + [
            f"input {k}: {done.get('inputs', {}).get(k, '<absent>')[:12]} -> {v[:12]}"
            for k, v in inputs.items() if done.get("inputs", {}).get(k) != v]
        raise StageMismatch(f"day {day} {mod.NAME} is done but its fingerprint changed "
                            f"({'; '.join(changes) or 'format version'}); rerun the day with --force")
    _check_inputs(run, cfg, mod, day)
    try:
        return _run(run, cfg, mod, day, fp, sl, inputs, final, partial, progress, quiet)
    except WriteRefused:
        raise
    except BaseException as e:
        writing = _newest_file(partial) or _newest_file(final) or str(partial)
        line = fault_line(e, writing=writing, run=str(run.root))
        if line is None:
            raise
        raise WriteRefused(line) from e


def _run(run: RunDir, cfg: CampaignConfig, mod: StageModule, day: int, fp: str, sl: dict, inputs: dict[str, str],
         final: Path, partial: Path, progress: Callable[..., Any] | None, quiet: bool) -> tuple[bool, dict[str, Any]]:
    if final.exists():  # published but killed before DONE.json: its files were never vouched for, redo it
        _event(run, "published_without_done_discarded", day=day, stage=mod.NAME,
               files=sorted(p.name for p in final.iterdir()))
        shutil.rmtree(final)
    if partial.exists() and mod.NAME not in RESUMES_IN_STAGE and any(partial.iterdir()):
        _event(run, "partial_discarded", day=day, stage=mod.NAME, files=sorted(p.name for p in partial.iterdir()))
        shutil.rmtree(partial)
    partial.mkdir(parents=True, exist_ok=True)
    input_dirs = {name: run.stage_dir(d, s) for name, (d, s) in mod.inputs(day, cfg).items()}
    ctx = StageContext(run=run, cfg=cfg, day=day, stage=mod.NAME, work=partial, input_dirs=input_dirs,
                       quiet=quiet, **({"progress": progress} if progress else {}))
    append_event(run.root, "stage_started", day=day, stage=mod.NAME, fingerprint=fp)
    t0 = time.monotonic()
    try:
        metrics = mod.run(ctx)
    except BaseException as e:
        kind = "stage_interrupted" if isinstance(e, KeyboardInterrupt) else "stage_failed"
        _event(run, kind, day=day, stage=mod.NAME, error=f"{type(e).__name__}: {e}"[:500],
               seconds=round(time.monotonic() - t0, 3))
        raise
    outputs = _seal(partial)
    crash_point(mod.NAME, day)
    os.replace(partial, final)
    fsync_dir(final.parent)
    crash_point(mod.NAME, day)
    record = {"stage": mod.NAME, "day": day, "format": mod.FORMAT, "fingerprint": fp, "config": sl,
              "inputs": inputs, "outputs": outputs, "metrics": metrics}
    write_json(final / DONE, record)
    append_event(run.root, "stage_finished", day=day, stage=mod.NAME, fingerprint=fp,
                 seconds=round(time.monotonic() - t0, 3), metrics=metrics)
    return True, record


def _event(run: RunDir, event: str, **fields: Any) -> None:
    """An event that must not hide the error being reported (the disk may be the thing that is full)."""
    try:
        append_event(run.root, event, **fields)
    except OSError:
        pass


_LIBRARY_TEMP = re.compile(r"\.tmp[A-Za-z0-9]{6}")


def is_temp(p: Path) -> bool:
    """A leftover of an interrupted atomic write: never an output. Ours are `.NAME.tmp`; safetensors (0.5 and
    later) writes through a Rust `NamedTempFile` in the same folder, `.tmp` and six random characters, which a
    kill mid-save leaves behind."""
    return (p.name.startswith(".") and p.name.endswith(".tmp")) or bool(_LIBRARY_TEMP.fullmatch(p.name))


def _seal(partial: Path) -> dict[str, str]:
    """Make `partial` publishable: leftover temp files removed, every file and directory fsynced (so the
    rename cannot reach the disk before the data does), and the outputs' sha256 returned."""
    outputs: dict[str, str] = {}
    dirs = [partial]
    for p in sorted(partial.rglob("*")):
        if p.is_dir():
            dirs.append(p)
        elif is_temp(p):
            p.unlink()
        elif p.is_file():
            outputs[p.relative_to(partial).as_posix()] = file_sha256(p)
            fd = os.open(p, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
    for d in reversed(dirs):
        fsync_dir(d)
    return outputs


def _newest_file(d: Path) -> str | None:
    """The most recently written file under `d` (the one a refused write was most likely going to)."""
    try:
        files = [p for p in d.rglob("*") if p.is_file()]
        return str(max(files, key=lambda p: p.stat().st_mtime_ns)) if files else None
    except OSError:
        return None


def damaged_outputs(stage_dir: Path, done: dict[str, Any], unlisted: bool = True) -> list[tuple[str, str]]:
    """(file, what is wrong) for every output of a published stage that is missing or whose sha256 differs
    from its DONE.json, and (with `unlisted`) every file there that DONE.json does not list."""
    out = []
    listed = done.get("outputs", {})
    for rel, digest in sorted(listed.items()):
        p = stage_dir / rel
        if not p.is_file():
            out.append((rel, "missing"))
        elif file_sha256(p) != digest:
            out.append((rel, "sha256 differs from DONE.json"))
    for p in sorted(stage_dir.rglob("*")) if unlisted else ():
        rel = p.relative_to(stage_dir).as_posix()
        if p.is_file() and rel != DONE and rel not in listed:
            out.append((rel, "not an output of the stage"))
    return out


def redo_command(run: RunDir, day: int, stage: str) -> str:
    """The command that recomputes a published stage (and what depends on it)."""
    if stage == "testset":
        return f"rm -r {run.root / 'testset'} && mdarqn campaign resume --run {run.root}"
    return f"mdarqn day run --day {day} --run {run.root} --force"


def _check_inputs(run: RunDir, cfg: CampaignConfig, mod: StageModule, day: int) -> None:
    """A stage reads only published inputs whose bytes are those their DONE.json recorded."""
    for d, s in mod.inputs(day, cfg).values():
        sdir = run.stage_dir(d, s)
        bad = damaged_outputs(sdir, read_done(sdir) or {}, unlisted=False)
        if bad:
            rel, why = bad[0]
            where = "the test set" if s == "testset" else f"day {d} {s}"
            raise DamagedArtifact(f"{sdir / rel}: damaged ({why}), {where} is needed by day {day} {mod.NAME}; "
                                  f"recompute it with `{redo_command(run, d, s)}`")


def stage_state(run: RunDir, day: int, stage: str) -> str:
    """done / partial / pending, from the directory alone (failed comes from events.jsonl)."""
    if read_done(run.stage_dir(day, stage)) is not None:
        return "done"
    if run.partial_dir(day, stage).exists() or run.stage_dir(day, stage).exists():
        return "partial"
    return "pending"
