"""The campaign: a frozen config in a run directory and its days of stages (DESIGN.md section 3).

Resume is: run the same command again. Every stage is skipped when done, continued from its in-stage
checkpoint when partial, and started when pending.
"""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from mdarqn_cli import __version__
from mdarqn_cli.config import CampaignConfig, ConfigError, from_dict
from mdarqn_cli.errors import UserError, WriteRefused, fault_line
from mdarqn_cli.protocol.atomic import canonical_json, write_text
from mdarqn_cli.protocol.device import CUDA_INSTALL, check_device, device_problem
from mdarqn_cli.protocol.engine import read_done, run_stage, stage_state
from mdarqn_cli.protocol.events import append_event
from mdarqn_cli.protocol.fingerprint import code_fingerprint, describe_difference
from mdarqn_cli.protocol.lock import CampaignLock
from mdarqn_cli.protocol.rundir import STAGES, RunDir
from mdarqn_cli.protocol.stages import stage_module


def _relpath(target: Path, start: Path) -> str:
    import os

    return os.path.relpath(target, start)


def _verify_fork(run: RunDir, fork: dict[str, Any]) -> None:
    """The parent's shared stages must still be the ones the fork was made from."""
    for rel, fp in fork.get("shared", {}).items():
        done = read_done(run.root / rel)
        if done is None or done["fingerprint"] != fp:
            raise UserError(f"{run.root}: shared stage {rel} of the parent {fork['parent']} changed or vanished "
                            f"since the fork; this fork's later days no longer follow from it")


def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                             text=True, timeout=5)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


#: What a `campaign new` racing this one may have written already: the locked check below decides then.
_BEING_CREATED = frozenset({"lock", "campaign.yaml", ".campaign.yaml.tmp", "events.jsonl"})


def config_fingerprint(cfg: CampaignConfig | dict[str, Any]) -> str:
    """sha256 of the canonical JSON of a resolved config: frozen at `campaign new`, checked on open."""
    data = cfg if isinstance(cfg, dict) else cfg.to_dict()
    return hashlib.sha256(canonical_json(data).encode()).hexdigest()


def _check_not_edited(run: RunDir, frozen: Any) -> None:
    """Refuse a campaign.yaml whose config was edited by hand after it was frozen, naming the keys (found
    against the config the journal recorded at creation)."""
    if not isinstance(frozen, dict) or "config_fingerprint" not in frozen:
        return  # frozen before config fingerprints were recorded
    config = frozen.get("config")
    if isinstance(config, dict) and config_fingerprint(config) == frozen["config_fingerprint"]:
        return
    created = next((e for e in run.events() if e.get("event") == "campaign_created"), None)
    changes = (describe_difference(created["config"], config) if created and isinstance(config, dict)
               and isinstance(created.get("config"), dict) else [])
    what = "; ".join(changes[:3]) or "the config no longer matches its frozen fingerprint"
    raise UserError(f"{run.campaign_file}: edited after it was frozen ({what}); a campaign's config cannot "
                    f"change: start a new campaign (or `mdarqn campaign fork`) with the new value")


def _make_run_dir(root: Path) -> Path | None:
    """Create the run directory; return the topmost directory created (to remove on failure), or None."""
    top = None
    for d in (root, *root.parents):
        if d.exists():
            break
        top = d
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        if top is not None and top.exists():
            shutil.rmtree(top, ignore_errors=True)
        blocker = next((d for d in root.parents if d.exists() and not d.is_dir()), None)
        why = f"{blocker} is a file, not a directory" if blocker else (e.strerror or str(e))
        raise UserError(f"{root}: cannot create the run directory ({why})") from None
    return top


def _check_logs(logs: list[str]) -> None:
    """Every recorded log exists and is an interaction log with steps (checked at `campaign new`)."""
    from mdarqn_cli.data.logs import InteractionLogReader

    for log in logs:
        p = Path(log)
        if not p.is_file():
            raise UserError(f"{log}: no such interaction log (--logs / env.logs)")
        try:
            with InteractionLogReader(p) as reader:
                n = len(reader)
        except UserError as e:
            why = str(e).splitlines()[0].removeprefix(f"{p}: ").removeprefix(f"{log}: ")
            raise UserError(f"{log}: not an interaction log ({why})") from None
        except Exception as e:  # noqa: BLE001 - any reader failure means the file is not one
            raise UserError(f"{log}: not an interaction log ({type(e).__name__}: {e})") from None
        if n == 0:
            raise UserError(f"{log}: an interaction log with no steps")


@dataclass
class Campaign:
    """An open campaign: its run directory and frozen config."""

    run: RunDir
    cfg: CampaignConfig
    frozen: dict[str, Any]
    progress: Callable[..., Any] | None = None
    quiet: bool = False
    _lock: CampaignLock | None = None

    # ------------------------------------------------------------------ creating and opening
    @classmethod
    def new(cls, path: str | Path, cfg: CampaignConfig, *, fork: dict[str, Any] | None = None) -> Campaign:
        """Freeze `cfg` into a new run directory (refuses one that already holds a campaign)."""
        run = RunDir(path)
        if run.exists():
            raise UserError(f"{run.root}: a campaign already exists here; resume it with "
                            f"`mdarqn campaign resume --run {path}` or choose another name")
        if run.root.exists() and not run.root.is_dir():
            raise UserError(f"{run.root}: exists and is not a directory")
        if run.root.is_dir() and any(p.name not in _BEING_CREATED for p in run.root.iterdir()):
            raise UserError(f"{run.root}: directory exists and is not empty")
        check_device(cfg.device)
        if cfg.env.kind == "recorded":
            _check_logs(cfg.env.logs)
        if cfg.precision == "auto":  # frozen as what it means on this machine, so a resume elsewhere is honest
            from mdarqn_cli.protocol.stages.common import resolved_precision

            cfg.precision = resolved_precision(cfg)
        created = _make_run_dir(run.root)
        lock = CampaignLock(run.root)
        try:
            lock.acquire()  # two `campaign new` on one path: one wins, the other is refused in one line
        except OSError as e:
            if created is not None:
                shutil.rmtree(created, ignore_errors=True)
            raise UserError(f"{run.root}: cannot write the campaign there ({e.strerror or e})") from None
        try:
            if run.exists():
                raise UserError(f"{run.root}: a campaign already exists here (created just now by another "
                                f"process); resume it with `mdarqn campaign resume --run {path}`")
            frozen = {"mdarqn_version": __version__, "git_commit": _git_commit(),
                      "code_fingerprint": code_fingerprint(), "config_fingerprint": config_fingerprint(cfg),
                      "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "config": cfg.to_dict()}
            if fork is not None:
                frozen["fork"] = fork
            write_text(run.campaign_file, yaml.safe_dump(frozen, sort_keys=True))
            append_event(run.root, "campaign_created", config=cfg.to_dict())
        except BaseException as e:
            if created is not None and not run.exists():  # leave nothing behind
                shutil.rmtree(created, ignore_errors=True)
            elif run.exists() and isinstance(e, OSError):  # frozen, but the journal could not be started
                run.campaign_file.unlink(missing_ok=True)
                if created is not None:
                    shutil.rmtree(created, ignore_errors=True)
            if isinstance(e, OSError):
                line = fault_line(e, writing=str(run.campaign_file))
                if line and e.errno in (28, 122):
                    raise WriteRefused(line) from e
                raise UserError(f"{run.root}: cannot write the campaign there ({e.strerror or e})") from None
            raise
        finally:
            lock.release()
        return cls(run=run, cfg=cfg, frozen=frozen)

    @classmethod
    def open(cls, path: str | Path | RunDir, *, check_code: bool = True,
             accept_code_change: bool = False) -> Campaign:
        """Open a run directory; refuse one whose frozen config is invalid or whose code differs
        (unless `accept_code_change`, which the journal records)."""
        run = path if isinstance(path, RunDir) else RunDir(path)
        if not run.exists():
            raise UserError(f"{run.root}: not a campaign directory (no campaign.yaml)")
        try:
            frozen = yaml.safe_load(run.campaign_file.read_text())
            _check_not_edited(run, frozen)
            cfg = from_dict(frozen["config"])
        except (yaml.YAMLError, KeyError, TypeError) as e:
            raise UserError(f"{run.campaign_file}: unreadable frozen config ({e})") from None
        except ConfigError as e:
            raise UserError(f"{run.campaign_file}: frozen config no longer valid: {e.problems[0]}") from None
        # A key added to the schema since the campaign was frozen takes its default, which by the project's
        # convention is the behaviour before the key existed (the paper's); any other difference is refused.
        diff = describe_difference(frozen["config"], cfg.to_dict(), ignore_added=True)
        if diff:
            raise UserError(f"{run.campaign_file}: config schema changed since the campaign was frozen "
                            f"({'; '.join(diff[:3])})")
        if frozen.get("fork"):
            _verify_fork(run, frozen["fork"])
        if check_code and frozen.get("code_fingerprint") != code_fingerprint():
            if accept_code_change:
                append_event(run.root, "code_change_accepted", frozen=frozen.get("code_fingerprint"),
                             running=code_fingerprint())
                return cls(run=run, cfg=cfg, frozen=frozen)
            raise UserError(f"{run.root}: refused: this campaign was frozen with mdarqn "
                            f"{frozen.get('mdarqn_version')} (commit {str(frozen.get('git_commit'))[:10]}, code "
                            f"{str(frozen.get('code_fingerprint'))[:12]}) and the installed code is "
                            f"{code_fingerprint()[:12]}; results may not reproduce. Run it with the code it was "
                            f"frozen with, or pass --accept-code-change to go on anyway (recorded in events.jsonl)")
        return cls(run=run, cfg=cfg, frozen=frozen)

    @classmethod
    def fork(cls, parent: str | Path, from_day: int, path: str | Path, overrides: list[str] | None = None,
             ablation: Any = None) -> Campaign:
        """A new campaign sharing days 1..from_day-1 of `parent` (referenced by relative symlinks, never
        copied) and differing from `from_day` on by `overrides`. `from_day` may be the day after the parent's
        last: the fork then extends a finished campaign (its `days` raised by an override, `--set days=N`).

        Honest fingerprints: the shared stages keep the parent's DONE records, so the fork's later stages
        chain to them; the fork freezes a snapshot of those fingerprints and refuses to open if the parent's
        shared days ever change (a forced rerun of the parent).
        """
        from mdarqn_cli.config import Ablation, apply_ablation, parse_override, set_dotted

        src = cls.open(parent, check_code=False)
        if not 2 <= from_day <= src.cfg.days + 1:
            raise UserError(f"--from-day {from_day}: expected 2..{src.cfg.days + 1} (day 1 shares nothing: "
                            f"use `campaign new`; {src.cfg.days + 1}, the day after the parent's last, extends it)")
        missing = [d for d in range(1, from_day) if not src.day_done(d)]
        if missing:
            raise UserError(f"{src.run.root}: days {missing} are not done; a fork shares only finished days")
        data = src.cfg.to_dict()
        for text in overrides or []:
            set_dotted(data, *parse_override(text))
        cfg = from_dict(apply_ablation(data, ablation or Ablation()))
        if cfg.days < from_day:
            raise UserError(f"the fork has {cfg.days} days; --from-day {from_day} leaves it nothing to run "
                            f"(give it more: --set days={from_day})")
        shared = {}
        for d in range(1, from_day):
            for s in STAGES:
                shared[f"day_{d:02d}/{s}"] = read_done(src.run.stage_dir(d, s))["fingerprint"]
        testset_mod = stage_module("testset")
        share_testset = (stage_state(src.run, 0, "testset") == "done"
                         and testset_mod.config_slice(src.cfg, 0) == testset_mod.config_slice(cfg, 0))
        if share_testset:
            shared["testset"] = read_done(src.run.stage_dir(0, "testset"))["fingerprint"]
        new_root = RunDir(path).root
        record = {"parent": str(src.run.root), "from_day": from_day, "shared": shared,
                  "overrides": list(overrides or [])}
        c = cls.new(new_root, cfg, fork=record)
        for rel in shared:
            link = c.run.root / rel
            link.parent.mkdir(parents=True, exist_ok=True)
            target = src.run.root / rel
            link.symlink_to(Path(_relpath(target, link.parent)), target_is_directory=True)
        append_event(c.run.root, "campaign_forked", parent=str(src.run.root), from_day=from_day)
        return c

    # ------------------------------------------------------------------ locking
    @contextmanager
    def locked(self):
        if self._lock is not None:
            yield self
            return
        self._lock = CampaignLock(self.run.root)
        self._lock.acquire()
        try:
            yield self
        finally:
            self._lock.release()
            self._lock = None

    # ------------------------------------------------------------------ running
    def run_stage(self, stage: str, day: int) -> tuple[bool, dict[str, Any]]:
        """Run one stage of one day (and the test set first when evaluate needs it)."""
        self._check_day(day)
        problem = device_problem(self.cfg.device) if stage_state(self.run, day, stage) != "done" else None
        if problem:  # checked before the stage builds a network on a device this machine lacks
            raise UserError(f"{self.run.root} learns on {self.cfg.device} but {problem}: {CUDA_INSTALL}, or move "
                            f"it: `mdarqn campaign set-device --run {self.run.root} cpu`")
        with self.locked():
            if stage == "evaluate" and stage_state(self.run, 0, "testset") != "done":
                t0 = time.monotonic()
                run_stage(self.run, self.cfg, stage_module("testset"), 0, progress=self.progress, quiet=self.quiet)
                self._finished(0, "testset", time.monotonic() - t0, {})
            t0 = time.monotonic()
            ran, done = run_stage(self.run, self.cfg, stage_module(stage), day, progress=self.progress,
                                  quiet=self.quiet)
            if ran:
                self._finished(day, stage, time.monotonic() - t0, done.get("metrics") or {})
            return ran, done

    def _finished(self, day: int, stage: str, seconds: float, metrics: dict[str, Any]) -> None:
        """Tell the progress reporter (when it wants to know) that a stage finished: one line in a log."""
        note = getattr(self.progress, "stage_finished", None)
        if note is not None:
            note(day, stage, seconds, metrics)

    def run_day(self, day: int, *, force: bool = False) -> list[tuple[str, bool]]:
        """All five stages of `day`; refuses when the day before is not done."""
        self._check_day(day)
        if day > 1 and not self.day_done(day - 1):
            first = next(d for d in range(1, day) if not self.day_done(d))
            raise UserError(f"day {day} needs day {day - 1} done first: run `mdarqn day run --day {first} "
                            f"--run {self.run.root}` (or `mdarqn campaign resume --run {self.run.root}`)")
        with self.locked():
            if force:
                self.discard_from(day)
            return [(s, self.run_stage(s, day)[0]) for s in STAGES]

    def resume(self, until_day: int | None = None) -> list[int]:
        """Run every stage not yet done, day by day, to `until_day` (default: the last day)."""
        if until_day is not None and not 1 <= until_day <= self.cfg.days:
            raise UserError(f"--until-day {until_day}: this campaign has days 1..{self.cfg.days}")
        last = until_day or self.cfg.days
        ran = []
        with self.locked():
            for day in range(1, last + 1):
                if not self.day_done(day):
                    self.run_day(day)
                    ran.append(day)
        return ran

    def discard_from(self, day: int) -> list[int]:
        """Delete the artifacts of `day` and every later day (a forced re-run)."""
        fork = self.frozen.get("fork")
        if fork and day < fork["from_day"]:
            raise UserError(f"day {day} is shared with the parent campaign {fork['parent']}; a fork can only "
                            f"rerun days {fork['from_day']}..{self.cfg.days}")
        gone = []
        with self.locked():
            for d in range(day, self.cfg.days + 1):
                dd = self.run.day_dir(d)
                if dd.exists():
                    shutil.rmtree(dd)
                    gone.append(d)
            append_event(self.run.root, "days_discarded", days=gone)
        return gone

    def set_device(self, device: str, *, discard: bool = False) -> dict[str, Any]:
        """Move the campaign to `device` (journalled as `device_changed`); see `protocol.device.set_device`."""
        from mdarqn_cli.protocol.device import set_device

        return set_device(self, device, discard=discard)

    # ------------------------------------------------------------------ inspecting
    def _check_day(self, day: int) -> None:
        if not 1 <= day <= self.cfg.days:
            raise UserError(f"--day {day}: this campaign has days 1..{self.cfg.days}")

    def day_done(self, day: int) -> bool:
        return all(stage_state(self.run, day, s) == "done" for s in STAGES)

    def status(self) -> list[dict[str, Any]]:
        """Rows of days x stages: state (done / partial / failed / pending), seconds, key metrics."""
        history = self.run.stage_history()
        rows = []
        for day in range(1, self.cfg.days + 1):
            row: dict[str, Any] = {"day": day, "stages": {}, "metrics": {}}
            for s in STAGES:
                st = self.run.stage_state(day, s)
                if st != "done" and (day, s) in history.failed:
                    st = "failed"
                row["stages"][s] = {"state": st, "seconds": history.seconds.get((day, s))}
                done = self.run.done(day, s)
                if done:
                    row["metrics"][s] = done.get("metrics", {})
            rows.append(row)
        return rows
