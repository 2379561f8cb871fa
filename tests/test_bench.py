"""`mdarqn bench --quick` runs end to end and writes JSON with every section (issue 6). No timing asserts."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from mdarqn_cli.agent.networks import make_stream
from mdarqn_cli.bench.reference import reference_q
from mdarqn_cli.bench.run import SECTIONS


def _positive(x) -> bool:
    return isinstance(x, int | float) and math.isfinite(x) and x > 0


@pytest.mark.skipif(os.environ.get("MDARQN_SLOW") != "1",
                    reason="bench --quick times every section (30-40 s with bf16 units, about a minute where bf16 is "
                           "emulated); set MDARQN_SLOW=1 (CI runs it)")
def test_bench_quick_writes_every_section(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    env = {**os.environ, "MUJOCO_GL": "egl"}
    res = subprocess.run([sys.executable, "-m", "mdarqn_cli", "bench", "--quick", "--learn-day", "--json", str(out)],
                         capture_output=True, text=True, env=env, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    data = json.loads(out.read_text())
    assert set(SECTIONS) <= set(data)
    assert data["quick"] is True
    assert all(_positive(data["peak"]["cpu"][k]) for k in ("fp32_gflops", "bf16_gflops"))
    learner = [r for r in data["learner"] if r["downsample"] == 1]
    (pooled,) = [r for r in data["learner"] if r["downsample"] != 1]  # agent.downsample, beside the paper's
    assert (pooled["model"], pooled["precision"], pooled["downsample"]) == ("mdarqn", "fp32", 3)
    assert _positive(pooled["speedup_vs_full_crop"])
    paper_flops = next(r["gflop_per_update"] for r in learner if (r["model"], r["precision"], r["reference"]) == (
        "mdarqn", "fp32", False))
    assert pooled["gflop_per_update"] < paper_flops / 3  # counted: the trunk does about a seventh of the paper's
    # MDARQN and MDQN, fp32 and bf16, plus one reference learner each, per device.
    assert {(r["model"], r["precision"], r["reference"]) for r in learner if r["device"] == "cpu"} == {
        (m, p, False) for m in ("mdarqn", "mdqn") for p in ("fp32", "bf16")} | {
        ("mdarqn", "fp32", True), ("mdqn", "fp32", True)}
    for r in learner:
        assert all(_positive(r[k]) for k in ("updates_per_s", "samples_per_s", "gflop_per_update", "mfu"))
        assert math.isclose(r["samples_per_s"], r["updates_per_s"] * r["batch"], rel_tol=1e-9)
        if not r["reference"]:
            assert _positive(r["speedup_vs_reference"])
            assert _positive(r["seconds_per_update_cached_target"]) and _positive(r["target_seconds_per_row"])
    # The same network does the same FLOPs however the update is organised (counted, not timed).
    by = {(r["model"], r["precision"], r["reference"]): r["gflop_per_update"] for r in learner}
    assert math.isclose(by[("mdarqn", "fp32", False)], by[("mdarqn", "fp32", True)], rel_tol=0.02)
    assert {d["precision"] for d in data["decision"]} == {"fp32", "bf16"}
    assert [c["workers"] for c in data["collect"]] == [1, 1, 2]
    assert all(_positive(c["steps_per_s"]) for c in data["collect"])
    assert all(_positive(data["logs"][k]["mb_per_s"]) for k in ("write", "read"))
    assert data["logs"]["read"]["steps"] == data["logs"]["write"]["steps"]
    assert all(_positive(data["replay"][k]) for k in ("samples_per_s", "s_rows_per_s", "s_next_rows_per_s"))
    assert _positive(data["memory"]["peak_rss_mb"])
    mem = data["memory"]
    assert mem["updates"] == data["sizes"]["mem_updates"] and 1 <= mem["target_rows_evaluated"] <= mem["memory_rows"]
    p = data["projection"]
    ld = data["learn_day"]  # --learn-day: measured with the stage's loop (quick: tiny), and used by the projection
    assert ld["updates"] == data["sizes"]["mem_updates"] and _positive(ld["seconds"]) and p["learn_day_measured"]
    assert math.isclose(p["learn_s"], p["days"] * ld["seconds"] * 800 / ld["updates"], rel_tol=1e-9)
    assert math.isclose(p["learn_day_s"], p["learn_day_updates_s"] + p["learn_day_targets_s"], rel_tol=1e-9)
    assert math.isclose(p["total_s"], p["collect_s"] + p["learn_s"] + p["evaluate_s"], rel_tol=1e-9)
    assert p["steps"] == 2009 * 4 + 620 + 809 + 583 + 1105 + 100 + 422 + 192 + 46 + 1009 * 2


def test_reference_learner_computes_the_same_q_values() -> None:
    """The reference's step-by-step NCHW loop and the network's batched trunk are the same function."""
    torch.manual_seed(3)
    x = torch.rand(2, 8, 198, 198)
    for model in ("mdarqn", "mdqn"):
        net = make_stream(model)
        with torch.no_grad():
            assert torch.allclose(net(x).q, reference_q(net, x), atol=1e-5)


def test_expected_distinct_rows_by_hand() -> None:
    from mdarqn_cli.bench.run import expected_distinct_rows

    assert math.isclose(expected_distinct_rows(2, 2), 1.5)  # 2 draws of 2 rows: 1 or 2 distinct, equally likely
    assert math.isclose(expected_distinct_rows(10, 1), 1.0)
    # a paper day: 20,000 draws over 7,500 rows reach about 93 % of them
    assert 6950 < expected_distinct_rows(7500, 20000) < 7000
