"""Read a run directory (DESIGN.md section 3) into plain per-day records for the report.

The report only reads, through `RunDir`'s read-only methods: it never takes the campaign lock, never
checks fingerprints and never needs the code the campaign was frozen with, so it works on a campaign in
progress, on a finished one made by another version, and on members of a sweep. A stage counts as done
when its DONE.json is readable; a `<stage>.partial/` folder is in progress; anything else is pending.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mdarqn_cli.errors import UserError
from mdarqn_cli.protocol.rundir import CAMPAIGN_FILE, STAGES, RunDir

#: The report's words for `RunDir.stage_state` (plus "failed", from the event journal).
_STATE_WORDS = {"done": "done", "partial": "in progress", "pending": "pending"}


@dataclass
class DayRecord:
    """One day of a campaign: stage states and what the finished stages measured."""

    day: int
    states: dict[str, str]  # stage -> done | in progress | failed | pending
    collect: dict[str, Any] | None = None  # collect/summary.json (else the DONE metrics)
    learn: dict[str, dict[str, float]] | None = None  # stream -> {td_loss, mean_max_q} (day means)
    learn_counts: dict[str, Any] | None = None  # updates, memory rows and experiences, handshakes in memory
    learn_curve: list[dict[str, Any]] = field(default_factory=list)  # learn/metrics.jsonl lines
    evaluate: dict[str, Any] | None = None  # evaluate/metrics.json

    @property
    def collect_ratio(self) -> float | None:
        """Successful handshakes over handshakes with an outcome (success or failure)."""
        if not self.collect:
            return None
        s, f = self.collect.get("handshake_success", 0), self.collect.get("handshake_failure", 0)
        return s / (s + f) if s + f else None

    @property
    def exploration_rate(self) -> float | None:
        """Share of non-greedy (exploring) steps: 1 - greedy_share (paper V-D, epsilon-greedy)."""
        if not self.collect or self.collect.get("greedy_share") is None:
            return None
        return 1.0 - float(self.collect["greedy_share"])


@dataclass
class RunData:
    """A campaign's frozen config (as a plain mapping) and its days."""

    root: Path
    config: dict[str, Any]
    days: list[DayRecord]

    @property
    def name(self) -> str:
        return self.root.name

    def get(self, dotted: str, default: Any = None) -> Any:
        """A config value by dotted key (`reward.failure_penalty`), `default` when absent."""
        node: Any = self.config
        for part in dotted.split("."):
            if not isinstance(node, dict) or part not in node:
                return default
            node = node[part]
        return node

    @property
    def streams(self) -> list[str]:
        return list(self.get("agent.streams", ["gray", "depth"]))

    @property
    def model(self) -> str:
        return str(self.get("agent.model", "mdarqn"))

    @property
    def augment(self) -> bool:
        return bool(self.get("augment.enabled", True))

    @property
    def attention(self) -> bool:
        return bool(self.get("agent.attention", True))

    @property
    def failure_penalty(self) -> float | None:
        v = self.get("reward.failure_penalty")
        return float(v) if v is not None else None

    @property
    def seed(self) -> int | None:
        v = self.get("seed")
        return int(v) if v is not None else None

    def last_evaluated(self) -> DayRecord | None:
        """The latest day whose evaluate stage is done (Table I and the overlays use it)."""
        done = [d for d in self.days if d.evaluate is not None]
        return done[-1] if done else None

    def days_done(self) -> int:
        return sum(all(s == "done" for s in d.states.values()) for d in self.days)


def sweep_member_dirs(path: Path) -> list[Path]:
    """Subfolders that are campaigns (a sweep's members), sorted by name; the sweep spec is not needed."""
    p = Path(path)
    if not p.is_dir():
        return []
    return sorted(d for d in p.iterdir() if d.is_dir() and RunDir(d).exists())


def _learn_means(done: dict[str, Any] | None, curve: list[dict[str, Any]],
                 streams: list[str]) -> dict[str, dict[str, float]] | None:
    """Per-stream day means: the DONE metrics, else the mean over metrics.jsonl."""
    out: dict[str, dict[str, float]] = {}
    metrics = (done or {}).get("metrics", {})
    for m in streams:
        vals: dict[str, float] = {}
        for k in ("td_loss", "mean_max_q"):
            if metrics.get(f"{m}_{k}") is not None:
                vals[k] = float(metrics[f"{m}_{k}"])
            else:
                xs = [float(r[m][k]) for r in curve if isinstance(r.get(m), dict) and r[m].get(k) is not None]
                if xs:
                    vals[k] = sum(xs) / len(xs)
        if vals:
            out[m] = vals
    return out or None


def read_day(run: RunDir, day: int, streams: list[str], failed: set[tuple[int, str]]) -> DayRecord:
    """What the run directory holds for `day`; stages not done contribute nothing but their state."""
    states = {s: _STATE_WORDS[run.stage_state(day, s)] for s in STAGES}
    for s in STAGES:
        if states[s] != "done" and (day, s) in failed:
            states[s] = "failed"
    rec = DayRecord(day=day, states=states)
    if rec.states["collect"] == "done":
        summary = run.collect_summary(day)
        rec.collect = summary if summary is not None else (run.done(day, "collect") or {}).get("metrics")
    if rec.states["learn"] == "done":
        done = run.done(day, "learn")
        rec.learn_curve = run.learn_metrics(day)
        rec.learn = _learn_means(done, rec.learn_curve, streams)
        metrics = (done or {}).get("metrics", {})
        fusion = [f"{m}_fusion_{k}" for m in streams for k in ("auc", "weight")]  # agent.fusion_weights
        rec.learn_counts = {k: metrics.get(k) for k in ("updates", "experiences", "memory_experiences",
                                                        "memory_handshakes_ok", "memory_handshakes_failed",
                                                        "draws_per_row", *fusion)}
    if rec.states["evaluate"] == "done":
        rec.evaluate = run.eval_metrics(day)
    return rec


def read_run(path: str | Path) -> RunData:
    """Read a campaign's run directory; a path that is not one is a UserError."""
    rd = RunDir(path)
    if not rd.exists():
        raise UserError(f"{path}: not a campaign directory (no {CAMPAIGN_FILE})")
    config = rd.frozen().get("config")
    if not isinstance(config, dict):
        raise UserError(f"{rd.campaign_file}: no `config` mapping in it")
    run = RunData(root=rd.root, config=config, days=[])
    n_days = int(run.get("days", 14))
    failed = set(rd.stage_history().failed)
    run.days = [read_day(rd, d, run.streams, failed) for d in range(1, n_days + 1)]
    return run
