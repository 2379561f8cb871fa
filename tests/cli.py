"""Running the real `mdarqn` command in a subprocess, hashing what a campaign wrote, and invariants of an evaluate
stage's metrics (shared by tests)."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "experiments" / "smoke.yaml"
NOT_DETERMINISTIC = {"campaign.yaml", "events.jsonl", "lock"}  # wall-clock times, pids by design


def mdarqn(*args: str, crash_at: str | None = None, check: bool = True,
           wrap: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    """Run `mdarqn ARGS` (under the command `wrap`, e.g. setpriv, when given) from the repository root."""
    env = {**os.environ, "MUJOCO_GL": "egl"}
    env.pop("MDARQN_CRASH_AT", None)
    if crash_at:
        env["MDARQN_CRASH_AT"] = crash_at
    r = subprocess.run([*wrap, sys.executable, "-m", "mdarqn_cli", *args], capture_output=True, text=True, env=env,
                       cwd=ROOT, timeout=600)
    if check:
        assert r.returncode == 0, r.stderr[-3000:]
    return r


def hashes(run: Path) -> dict[str, str]:
    return {p.relative_to(run).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(run.rglob("*")) if p.is_file() and p.name not in NOT_DETERMINISTIC}


def difference(run: Path, twin: Path) -> str:
    """What differs between two campaigns `hashes` calls different, for an assertion's message: the files on one
    side only, and per differing file the first differing line (text) or, for safetensors, each differing tensor
    with how many of its elements differ and by how much at most (an exact-resume failure of one ulp in one
    weight reads differently from one of a whole update)."""
    import json

    ha, hb = hashes(run), hashes(twin)
    out = [f"only in {run}: {sorted(set(ha) - set(hb))}", f"only in {twin}: {sorted(set(hb) - set(ha))}"]
    for name in sorted(k for k in set(ha) & set(hb) if ha[k] != hb[k]):
        a, b = run / name, twin / name
        if name.endswith(".safetensors"):
            from safetensors.torch import load_file

            ta, tb = load_file(str(a)), load_file(str(b))
            rows = []
            for k in sorted(set(ta) | set(tb)):
                x, y = ta.get(k), tb.get(k)
                if x is None or y is None or x.shape != y.shape or x.dtype != y.dtype:
                    shapes = [None if t is None else tuple(t.shape) for t in (x, y)]
                    rows.append(f"{k}: {shapes[0]} vs {shapes[1]}")
                elif not x.equal(y):
                    d = (x.double() - y.double()).abs()
                    rows.append(f"{k}: {int((d > 0).sum())} of {d.numel()} elements, max |diff| {float(d.max()):.3g}")
            out.append(f"{name}: {len(rows)} tensors differ: " + "; ".join(rows[:6]))
        elif name.endswith((".json", ".jsonl", ".yaml", ".txt")):
            la, lb = a.read_text().splitlines(), b.read_text().splitlines()
            i = next((i for i, (x, y) in enumerate(zip(la, lb, strict=False)) if x != y), min(len(la), len(lb)))
            out.append(f"{name}: line {i + 1} of {len(la)} / {len(lb)}: "
                       f"{json.dumps(la[i][:300] if i < len(la) else None)} vs "
                       f"{json.dumps(lb[i][:300] if i < len(lb) else None)}")
        else:
            out.append(f"{name}: {a.stat().st_size} vs {b.stat().st_size} bytes")
    return "\n".join(out)


def events(run: Path) -> list[dict]:
    """The run's journal, events.jsonl, as dicts."""
    import json

    return [json.loads(line) for line in (run / "events.jsonl").read_text().splitlines() if line.strip()]


def assert_per_label_agrees_with_table1(test_metrics: dict) -> None:
    """An evaluate stage's `test` metrics: each network's accuracy per label (`per_label`) adds up to its Table I
    figures, which are computed apart from it: the labels' steps to the test steps, their right choices to the
    accuracy, their action counts to the actions chosen, and their handshakes to TPR and FPR."""
    for name, m in test_metrics.items():
        labels = m["per_label"]
        assert sum(v["steps"] for v in labels.values()) == m["steps"], name
        right = sum(v["steps"] * v["accuracy"] for v in labels.values())
        assert right == pytest.approx(m["steps"] * m["accuracy"]), name
        assert [sum(v["actions"][a] for v in labels.values()) for a in range(4)] == m["actions"], name
        hs_ok = [v for k, v in labels.items() if "S" in k.split(":")[0]]
        assert sum(v["steps"] for v in hs_ok) == m["positives"], name
        if m["tpr"] is not None:
            assert sum(v["actions"][3] for v in hs_ok) == pytest.approx(m["tpr"] * m["positives"]), name
        for k, v in labels.items():
            assert sum(v["actions"]) == v["steps"] and 0.0 <= v["accuracy"] <= 1.0, (name, k)


def assert_ranking_agrees_with_greedy(test_metrics: dict) -> None:
    """An evaluate stage's `test` metrics: each network's handshake ranking (AUC, median margins) agrees with its
    greedy TPR and FPR, which are computed apart from it. The greedy action is the handshake exactly where the
    margin is above 0, so a median margin above (below) 0 means a rate of at least (at most) one half."""
    for name, m in test_metrics.items():
        rk = m["handshake_ranking"]
        assert rk["auc"] is None or 0.0 <= rk["auc"] <= 1.0, name
        # offering at half the ready steps offers at least one, so its precision is a share, and one above 0
        assert rk["offer_precision"] is None or 0.0 < rk["offer_precision"] <= 1.0, name
        for med, rate in ((rk["margin_acceptable"], m["tpr"]), (rk["margin_other"], m["fpr"])):
            if med is not None and rate is not None and med != 0:
                assert rate >= 0.5 if med > 0 else rate <= 0.5, (name, med, rate)


def assert_reward_ties_agree(run: Path, day: int = 1) -> int:
    """A campaign's test set and one evaluated day: the steps the reward leaves to chance agree with the labels,
    which are recorded apart from them. Every step where only waiting is right, and no other, records its tied
    actions, wait first, among wait, look and wave; the test set stage's `ceiling.reward_ties` counts those steps
    and shares, with its accuracy between the ceiling and the ceiling less 2/3 of their share; each network's
    `reward_ties` counts the steps with a tied gesture, and its tied gestures chosen are among its look and wave
    choices on the wait-only label. Returns how many wait-only steps the test set has."""
    import json

    from mdarqn_cli.data.logs import InteractionLogReader

    recs = InteractionLogReader(run / "testset" / "testset.mcap").records()
    assert all("reward_ties" in (r.get("extra") or {}) for r in recs)
    ties = [r["extra"]["reward_ties"] for r in recs]
    wait_only = [list(r["oracle"]["acceptable"]) == [0] for r in recs]
    assert [t is not None for t in ties] == wait_only
    assert all(t[0] == 0 and set(t) <= {0, 1, 2} and len(set(t)) == len(t) for t in ties if t is not None)
    n = sum(wait_only)
    c = json.loads((run / "testset" / "DONE.json").read_text())["metrics"]["ceiling"]
    rt = c["reward_ties"]
    assert rt["wait_only_states"] == n
    if n:
        assert rt["wave_as_wait"] == pytest.approx(sum(2 in t for t in ties if t) / n)
        assert rt["look_as_wait"] == pytest.approx(sum(1 in t for t in ties if t) / n)
    assert c["accuracy"] - 2 / 3 * n / len(recs) - 1e-12 <= rt["accuracy"] <= c["accuracy"] + 1e-12
    m = json.loads((run / f"day_{day:02d}" / "evaluate" / "metrics.json").read_text())
    tied_steps = sum(bool(set(t) - {0}) for t in ties if t)
    for name, v in m["test"].items():
        rt = v["reward_ties"]
        assert rt["steps"] == tied_steps and rt["untied_steps"] == len(recs) - tied_steps, name
        ww = v["per_label"].get("W:W", {"actions": [0, 0, 0, 0]})
        assert rt["chosen"] <= ww["actions"][1] + ww["actions"][2], name
        # right choices on the tied steps are waits there: at most the tied steps less the tied gestures chosen
        untied_right = rt["untied_steps"] * (rt["untied_accuracy"] or 0.0)
        assert -1e-9 <= v["steps"] * v["accuracy"] - untied_right <= tied_steps - rt["chosen"] + 1e-9, name
    from mdarqn_cli.evaluation.baselines import test_set_baselines

    free = test_set_baselines(run / "testset" / "testset.mcap")["untied"]
    assert (free["steps"] if free else 0) == len(recs) - tied_steps
    return n


def assert_gesture_ranking_agrees_with_labels(test_metrics: dict) -> None:
    """An evaluate stage's `test` metrics: each network's gesture ranking is well formed and agrees with its
    greedy choices where only waiting is right (`per_label`'s "W:W"), computed apart from it: a gesture whose median
    lead over waiting is above 0 there beats waiting on at least half of those steps, so waiting is chosen on at
    most half of them."""
    for name, m in test_metrics.items():
        gr = m["gesture_ranking"]
        assert set(gr) == {"look", "wave"}, name
        for g, r in gr.items():
            assert r["auc"] is None or 0.0 <= r["auc"] <= 1.0, (name, g)
            assert r["lead_spread"] is not None and r["lead_spread"] >= 0.0, (name, g)
            if r["lead_spread"] == 0.0:  # one lead at every step: the two kinds tie
                assert r["auc"] in (None, 0.5), (name, g)
            wait_only = m["per_label"].get("W:W")
            if wait_only is not None and r["lead_wait_only"] is not None and r["lead_wait_only"] > 0:
                assert wait_only["actions"][0] <= wait_only["steps"] / 2, (name, g)
