"""Replay memory over a campaign's day logs (paper V-D; DESIGN.md section 4, "Learning").

The memory holds the N most recent experiences (N = 3750) across the days added so far. An experience
is a logged step i whose successor i + 1 is in the same log with the same day and episode and the next
step number: s' is the successor's state, so frames are never stored twice and s' never crosses a day
or episode boundary (the last step of a day or episode is not sampled as s; DESIGN section 4 lets us
pick that over a terminal flag). Each experience has the rows its day's augmentation plan gives it
(1 without augmentation, 2 with), and sampling is uniform over those rows.

Frames stay in the MCAP logs and are decoded on demand (with a small LRU cache), so a paper-scale
memory needs the memory of its index, not the 5+ GB of its frames.
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path

import numpy as np

from mdarqn_cli.constants import CROP, HANDSHAKE, MODALITIES, N_STEP_CUTS
from mdarqn_cli.data.augment import AugmentationPlan, apply_crop, scale_into
from mdarqn_cli.data.logs import InteractionLogReader
from mdarqn_cli.errors import DataError

PAPER_CAPACITY = 3750


def experience_steps(records: list[dict]) -> np.ndarray:
    """Positions i in a log whose record i + 1 continues the same day and episode (its s' exists)."""
    keep = [i for i in range(len(records) - 1)
            if records[i + 1]["day"] == records[i]["day"]
            and records[i + 1]["episode"] == records[i]["episode"]
            and records[i + 1]["step"] == records[i]["step"] + 1]
    return np.asarray(keep, dtype=np.int64)


class ReplayMemory:
    """The most recent `capacity` experiences across added day logs, sampled uniformly by plan row."""

    def __init__(self, capacity: int = PAPER_CAPACITY, cache_steps: int = 64) -> None:
        if capacity < 1:
            raise ValueError("replay capacity must be at least 1")
        self.capacity = int(capacity)
        self._cache_steps = int(cache_steps)
        self._readers: list[InteractionLogReader | None] = []
        self._records: list[list[dict]] = []
        self._experiences: list[np.ndarray] = []
        #: Per added log, whether each step has a successor (is an experience): where an n-step return stops.
        self._has_next: list[np.ndarray] = []
        self._plans: list[AugmentationPlan] = []
        self._cache: OrderedDict[tuple[int, int, str], np.ndarray] = OrderedDict()
        self._rows = np.zeros((0, 5), dtype=np.int64)  # log, step, x0, y0, mirror
        #: Per added log, the positions of its experiences still in memory.
        self._kept: list[np.ndarray] = []
        #: Experiences (steps with a successor) in memory: at most `capacity`.
        self.n_experiences = 0

    def add_day(self, log_path: str | Path, plan: AugmentationPlan) -> None:
        """Add a day's log and its augmentation plan; the oldest experiences beyond capacity drop out.

        Plan rows whose step has no successor in the log (a day's or episode's last step) are ignored.
        """
        reader = InteractionLogReader(log_path)
        records = reader.records()
        try:
            plan.validate(len(records))
        except ValueError as e:
            reader.close()
            raise DataError(f"{log_path}: {e}") from None
        self._readers.append(reader)
        self._records.append(records)
        self._experiences.append(experience_steps(records))
        has_next = np.zeros(len(records), dtype=bool)
        has_next[self._experiences[-1]] = True
        self._has_next.append(has_next)
        self._plans.append(plan)
        self._rebuild()

    def _rebuild(self) -> None:
        remaining = self.capacity
        kept: list[np.ndarray] = [np.zeros(0, np.int64)] * len(self._experiences)
        for k in range(len(self._experiences) - 1, -1, -1):  # newest log first
            exp = self._experiences[k]
            take = min(remaining, exp.shape[0])
            kept[k] = exp[exp.shape[0] - take:]
            remaining -= take
        rows = []
        for k, plan in enumerate(self._plans):
            if kept[k].shape[0] == 0:
                if self._readers[k] is not None:
                    self._readers[k].close()
                    self._readers[k] = None
                continue
            mask = np.isin(plan.step, kept[k])
            n = int(mask.sum())
            rows.append(np.stack([np.full(n, k, np.int64), plan.step[mask], plan.x0[mask], plan.y0[mask],
                                  plan.mirror[mask].astype(np.int64)], axis=1))
        self._rows = np.concatenate(rows) if rows else np.zeros((0, 5), np.int64)
        self._kept = kept
        self.n_experiences = int(sum(x.shape[0] for x in kept))

    def handshake_outcomes(self) -> tuple[int, int]:
        """(successful, failed) handshakes among the experiences in memory (action handshake, reward > 0 / not).

        The successes are the only experiences whose target tells a ready person from anyone else (paper V-C's
        +1), so their number bounds what a day's learner can learn of the handshake cue (README "Starved of
        successful handshakes": with 24 of them and centre crops only, a day-1 learner's held-out handshake AUC
        falls back to chance after 300 updates).
        """
        outcomes = [ok for _, _, ok in self.handshakes()]
        return int(sum(outcomes)), len(outcomes) - int(sum(outcomes))

    def handshakes(self) -> list[tuple[int, int, bool]]:
        """(log, step, succeeded) of every handshake experience in memory (action handshake; reward > 0 is a
        success), in add order: what `agent.reliability` scores each stream on."""
        out = []
        for k, (records, kept) in enumerate(zip(self._records, self._kept, strict=True)):
            for i in kept.tolist():
                r = records[i]
                if int(r["action"]) == HANDSHAKE:
                    out.append((k, int(i), float(r["reward"]) > 0))
        return out

    def frames(self, log: int, step: int, modality: str) -> np.ndarray:
        """A step's whole frames of one modality (uint8 grey / uint16 depth [8, 240, 320]), as logged."""
        return self._frames(int(log), int(step), modality)

    def __len__(self) -> int:
        """The number of sampleable (experience, variant) rows."""
        return int(self._rows.shape[0])

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """`n` row ids drawn uniformly with replacement."""
        if len(self) == 0:
            raise DataError("replay memory is empty: no experience has a successor step")
        return rng.integers(0, len(self), size=int(n), dtype=np.int64)

    def rows(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        """Where rows come from: log index (in add order), step position, crop box and mirror flag."""
        r = self._rows[np.asarray(rows, dtype=np.int64)]
        return {"log": r[:, 0], "step": r[:, 1], "x0": r[:, 2], "y0": r[:, 3], "mirror": r[:, 4].astype(bool)}

    def n_step(self, rows: np.ndarray, n: int, cut: str = "none") -> dict[str, np.ndarray]:
        """The next `n` steps of each row's experience, for an n-step return (`learn.n_step`, a named deviation):
        "r_seq" float32 [B, n] and "a_seq" int64 [B, n], the rewards and actions of steps i, i + 1, ...;
        "n_steps" int64 [B], how many of them the return sums (m <= n: it stops where the day or episode ends,
        at the last step with a successor), so that s' is step i + m. Entries past m are 0. With `cut`
        "exploratory" (`learn.n_step_cut`, a named deviation: Watkins's Q(lambda)) m also stops before the first
        step i + m, m >= 1, whose logged action was exploratory ("greedy" false): the return is the greedy
        policy's."""
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}")
        if cut not in N_STEP_CUTS:
            raise ValueError(f"cut must be one of {N_STEP_CUTS}, got {cut!r}")
        info = self.rows(rows)
        b = len(info["log"])
        out = {"r_seq": np.zeros((b, n), np.float32), "a_seq": np.zeros((b, n), np.int64),
               "n_steps": np.ones(b, np.int64)}
        for j, (k, i) in enumerate(zip(info["log"].tolist(), info["step"].tolist(), strict=True)):
            records, has_next = self._records[k], self._has_next[k]
            m = 1
            while m < n and has_next[i + m] and (cut == "none" or records[i + m]["greedy"]):
                m += 1
            for t in range(m):
                out["r_seq"][j, t] = records[i + t]["reward"]
                out["a_seq"][j, t] = records[i + t]["action"]
            out["n_steps"][j] = m
        return out

    def _frames(self, log: int, step: int, modality: str) -> np.ndarray:
        key = (log, step, modality)
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        reader = self._readers[log]
        assert reader is not None  # rows only point at logs that still hold experiences
        frames = reader.frames(step, modality)
        if frames is None:
            rec = self._records[log][step]
            raise DataError(f"{reader.path}: step (day {rec['day']}, step {rec['step']}) has no {modality} "
                            f"frames (the log has {', '.join(reader.modalities(step)) or 'none'})")
        self._cache[key] = frames
        if len(self._cache) > self._cache_steps * len(MODALITIES):
            self._cache.popitem(last=False)
        return frames

    def batch(self, rows: np.ndarray, modalities: tuple[str, ...] = MODALITIES,
              parts: tuple[str, ...] = ("s", "s_next"), depth_max_mm: int | None = None,
              n_step: int = 1, n_step_cut: str = "none") -> dict[str, np.ndarray]:
        """Minibatch (s, a, r, s') for `rows`: raw [B, 8, 198, 198] crops, one box and mirror per row
        applied to s and s' alike (paper V-E), "a" int64 [B], "r" float32 [B].

        `parts` picks which states to decode: the learn stage asks for s' only for experiences whose
        target values it has not computed yet (decoding is most of the sampler's cost). With
        `depth_max_mm` the states come as float32 network input instead (`augment.to_network_input`'s
        values), cut, scaled and converted in one pass per frame. With `n_step` n > 1 the batch also holds
        `n_step(rows, n, n_step_cut)`'s arrays and s' is step i + m, m = "n_steps" (the state an n-step return
        bootstraps from).
        """
        if not set(parts) <= {"s", "s_next"}:
            raise ValueError(f"parts must be among ('s', 's_next'), got {parts}")
        info = self.rows(rows)
        logs, steps = info["log"], info["step"]
        recs = [self._records[k][i] for k, i in zip(logs, steps, strict=True)]
        out: dict[str, np.ndarray] = {"a": np.array([r["action"] for r in recs], np.int64),
                                      "r": np.array([r["reward"] for r in recs], np.float32)}
        x0, y0, mirror = info["x0"], info["y0"], info["mirror"]
        ahead = np.ones(len(steps), np.int64)
        if n_step > 1:
            out.update(self.n_step(rows, n_step, n_step_cut))
            ahead = out["n_steps"]
        for m in modalities:
            if m not in MODALITIES:
                raise ValueError(f"unknown modality {m!r}")
        # Row by row, each step's modalities one after the other: a step's grey and depth frames share the
        # log's chunks, so the reader decompresses each chunk once (modality by modality, twice: bench).
        for b, (k, i) in enumerate(zip(logs, steps, strict=True)):
            for part, shift in (("s", 0), ("s_next", int(ahead[b]))):
                if part not in parts:
                    continue
                for m in modalities:
                    frames = self._frames(int(k), int(i) + shift, m)
                    key = f"{part}_{m}"
                    if key not in out:  # each crop is cut straight from the cached frames (as crop_batch does)
                        dtype = frames.dtype if depth_max_mm is None else np.float32
                        out[key] = np.empty((len(steps), *frames.shape[:-2], CROP, CROP), dtype)
                    crop = apply_crop(frames, int(x0[b]), int(y0[b]), bool(mirror[b]))
                    if depth_max_mm is None:
                        out[key][b] = crop
                    else:
                        scale_into(out[key][b], crop, m, depth_max_mm)
        return out

    def close(self) -> None:
        for r in self._readers:
            if r is not None:
                r.close()
        self._readers = [None] * len(self._readers)
        self._cache.clear()
