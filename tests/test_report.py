"""Reports: tables and figures read back from hand-written run directories (contract of DESIGN.md section 3).

Every expected figure below is computed by hand from the numbers written into the fixture files, or
taken from the paper / the authors' released histories, never from the report code's own output.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from cli import (
    assert_gesture_ranking_agrees_with_labels,
    assert_per_label_agrees_with_table1,
    assert_ranking_agrees_with_greedy,
    assert_reward_ties_agree,
)
from PIL import Image

from mdarqn_cli.errors import UserError
from mdarqn_cli.report import report, report_campaign, report_sweep
from mdarqn_cli.report.paper import PAPER_TABLE1, REAL_ROBOT_DAYS
from mdarqn_cli.report.rundata import read_run
from mdarqn_cli.report.tables import (
    collection_table,
    evaluation_table,
    learning_table,
    mean_std,
    ordering,
    penalty_groups,
    penalty_table,
    ranking_table,
    table1,
)

ROOT = Path(__file__).resolve().parents[1]
STAGES = ("collect", "augment", "learn", "update_target", "evaluate")


# ------------------------------------------------------------------------------------ fixture writers

def make_campaign(root: Path, *, days: int = 3, model: str = "mdarqn", augment: bool = True,
                  attention: bool = True, streams: tuple[str, ...] = ("gray", "depth"), penalty: float = 0.1,
                  seed: int = 0) -> Path:
    root.mkdir(parents=True)
    config = {"days": days, "seed": seed, "agent": {"model": model, "attention": attention,
                                                    "streams": list(streams)},
              "augment": {"enabled": augment}, "reward": {"failure_penalty": penalty}, "env": {"kind": "sim"}}
    (root / "campaign.yaml").write_text(yaml.safe_dump({"config": config, "mdarqn_version": "0.1.0",
                                                        "git_commit": None, "code_fingerprint": "x",
                                                        "created": "2026-12-12T00:00:00Z"}))
    (root / "events.jsonl").write_text("")
    return root


def done(stage_dir: Path, day: int, metrics: dict) -> None:
    stage_dir.mkdir(parents=True, exist_ok=True)
    (stage_dir / "DONE.json").write_text(json.dumps({"stage": stage_dir.name, "day": day, "format": 1,
                                                     "fingerprint": "f", "config": {}, "inputs": {},
                                                     "outputs": {}, "metrics": metrics}))


def write_collect(root: Path, day: int, steps: int, actions: list[int], success: int, failure: int,
                  greedy_share: float, hands: dict | None = None) -> None:
    d = root / f"day_{day:02d}" / "collect"
    summary = {"steps": steps, "actions": actions, "handshake_success": success, "handshake_failure": failure,
               "greedy_share": greedy_share, "reward_sum": success - 0.1 * failure, "epsilon_first": 1.0,
               "epsilon_last": 0.9, "logged_only": False}
    if hands is not None:
        summary["hands_in_view"] = hands
    d.mkdir(parents=True)
    (d / "summary.json").write_text(json.dumps(summary))
    done(d, day, {k: summary[k] for k in ("steps", "actions", "handshake_success", "handshake_failure",
                                          "greedy_share", "reward_sum")})


def write_learn(root: Path, day: int, curve: list[dict], done_metrics: dict | None = None) -> None:
    d = root / f"day_{day:02d}" / "learn"
    d.mkdir(parents=True)
    lines = [json.dumps({"update": i + 1, **r}) + "\n" for i, r in enumerate(curve)]
    (d / "metrics.jsonl").write_text("".join(lines))
    done(d, day, done_metrics if done_metrics is not None else {"updates": len(curve), "experiences": 20})


def write_simple_stages(root: Path, day: int) -> None:
    for s in ("augment", "update_target"):
        done(root / f"day_{day:02d}" / s, day, {})


def write_evaluate(root: Path, day: int, accuracy: float | None, tpr: float | None, fpr: float | None,
                   hs_success: int, hs_attempts: int, overlays: list[dict] | None = None,
                   streams: tuple[str, ...] = ("gray", "depth")) -> None:
    d = root / f"day_{day:02d}" / "evaluate"
    (d / "attention").mkdir(parents=True)
    test = {"fused": {"steps": 8, "accuracy": accuracy, "tpr": tpr, "fpr": fpr, "positives": 2,
                      "negatives": 6}}
    for m in streams:
        test[m] = {"steps": 8, "accuracy": 0.5, "tpr": None, "fpr": 0.0, "positives": 2, "negatives": 6}
    overlays = overlays or []
    for o in overlays:
        Image.fromarray(np.full((40, 120, 3), 200, np.uint8)).save(d / o["file"])
    metrics = {"day": day, "test": test,
               "live": {"steps": 10, "actions": [1, 2, 3, 4], "handshake_attempts": hs_attempts,
                        "handshake_success": hs_success,
                        "handshake_ratio": hs_success / hs_attempts if hs_attempts else None},
               "overlays": overlays}
    (d / "metrics.json").write_text(json.dumps(metrics))
    done(d, day, {"accuracy": accuracy, "tpr": tpr, "fpr": fpr,
                  "handshake_ratio": metrics["live"]["handshake_ratio"]})


def full_day(root: Path, day: int, accuracy: float, *, tpr: float = 0.5, fpr: float = 0.25,
             hs: tuple = (3, 4), streams: tuple[str, ...] = ("gray", "depth"),
             overlays: list[dict] | None = None) -> None:
    write_collect(root, day, 10, [1, 2, 3, 4], 1, 3, 0.2)
    write_simple_stages(root, day)
    write_learn(root, day, [{m: {"td_loss": 0.1, "mean_max_q": 0.5} for m in streams}])
    write_evaluate(root, day, accuracy, tpr, fpr, hs[0], hs[1], overlays, streams)


def panel(step: int, chosen: int, oracle: int, acceptable: list[int], correct: bool) -> dict:
    return {"file": f"attention/test_{step:04d}.png", "step": step, "chosen": chosen, "oracle": oracle,
            "acceptable": acceptable, "correct": correct, "q_fused": [0.1, 0.2, 0.3, 0.4]}


def referenced_files(html: str) -> list[str]:
    return re.findall(r'(?:src|href)="([^"]+)"', html)


def md_images(md: str) -> list[str]:
    return re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)


# ------------------------------------------------------------------------------------ the paper's numbers

def test_real_robot_days_agree_with_the_released_histories_totals():
    # FACTS.md: 13,931 steps in all; success while exploring 0.28 overall, 0.17-0.24 on days 1-2.
    assert len(REAL_ROBOT_DAYS) == 14
    assert sum(d.steps for d in REAL_ROBOT_DAYS) == 13931
    for d in REAL_ROBOT_DAYS:
        assert sum(d.actions) == d.steps, d.day
        assert d.handshake_success + d.handshake_failure <= d.actions[3], d.day
    s = sum(d.handshake_success for d in REAL_ROBOT_DAYS)
    f = sum(d.handshake_failure for d in REAL_ROBOT_DAYS)
    assert round(s / (s + f), 2) == 0.28
    assert round(REAL_ROBOT_DAYS[0].success_ratio, 2) == 0.17
    assert round(REAL_ROBOT_DAYS[1].success_ratio, 2) == 0.24


def test_paper_table1_carries_the_reported_handshake_ratios():
    assert PAPER_TABLE1["MDARQN(Aug)"]["handshake_ratio"] == 0.74
    assert PAPER_TABLE1["MDQN"]["handshake_ratio"] == 0.48


def test_mean_std_is_the_sample_standard_deviation():
    mu, sd, n = mean_std([0.7, 0.8, 0.9])
    assert (round(mu, 12), round(sd, 12), n) == (0.8, 0.1, 3)
    assert mean_std([0.5]) == (0.5, None, 1)
    assert mean_std([]) == (None, None, 0)


# ------------------------------------------------------------------------------------ one campaign

def test_collection_table_shows_each_day_beside_the_real_robot(tmp_path):
    root = make_campaign(tmp_path / "c", days=3)
    write_collect(root, 1, 10, [1, 2, 3, 4], 1, 3, 0.2, hands={"steps": 3, "offered": 2, "taken": 1})
    write_collect(root, 2, 30, [5, 5, 10, 10], 6, 2, 0.6)  # a summary from before hands_in_view
    t = collection_table(read_run(root))
    d1 = t.row("1")
    assert d1["Hand in view: steps/offered/taken"] == "3/2/1"
    assert t.row("2")["Hand in view: steps/offered/taken"] == "n/a"
    assert t.row("all")["Hand in view: steps/offered/taken"] == "3/2/1"  # summed over the days that have it
    assert d1["Steps"] == "10" and d1["W/L/H/S"] == "1/2/3/4"
    assert d1["HS success/failure"] == "1/3"
    assert d1["HS success ratio"] == "0.250"  # 1 / (1 + 3)
    assert d1["Exploration rate"] == "0.800"  # 1 - 0.2
    assert d1["Robot steps"] == "2009" and d1["Robot HS success/failure"] == "83/409"
    assert d1["Robot HS success ratio"] == "0.169"  # 83 / 492
    assert t.row("2")["HS success ratio"] == "0.750"  # 6 / 8
    assert t.row("3")["Steps"] == "pending" and t.row("3")["Robot steps"] == "620"
    tot = t.row("all")
    assert tot["Steps"] == "40" and tot["W/L/H/S"] == "6/7/13/14"
    assert tot["HS success ratio"] == "0.583"  # 7 / 12
    assert tot["Exploration rate"] == "0.500"  # 1 - (0.2 * 10 + 0.6 * 30) / 40
    assert tot["Robot steps"] == str(2009 + 2009)  # the days collected here: 1 and 2
    assert tot["Robot HS success/failure"] == f"{83 + 119}/{409 + 367}"


def test_learning_table_takes_done_metrics_else_the_mean_of_metrics_jsonl(tmp_path):
    root = make_campaign(tmp_path / "c", days=2)
    curve = [{"gray": {"td_loss": 0.1, "mean_max_q": 1.0}, "depth": {"td_loss": 0.5, "mean_max_q": 2.0}},
             {"gray": {"td_loss": 0.3, "mean_max_q": 3.0}, "depth": {"td_loss": 0.7, "mean_max_q": 4.0}}]
    write_learn(root, 1, curve, {"updates": 2, "experiences": 18})  # no per-stream means: from the curve
    write_learn(root, 2, curve, {"updates": 2, "experiences": 36, "memory_experiences": 18,
                                 "memory_handshakes_ok": 3, "memory_handshakes_failed": 5, "draws_per_row": 1.389,
                                 "gray_td_loss": 0.25,
                                 "gray_mean_max_q": 9.0, "depth_td_loss": 0.125, "depth_mean_max_q": 8.0})
    t = learning_table(read_run(root))
    assert t.row("1")["gray TD loss"] == "0.2000" and t.row("1")["gray mean max-Q"] == "2.0000"
    assert t.row("1")["depth TD loss"] == "0.6000" and t.row("1")["depth mean max-Q"] == "3.0000"
    assert t.row("1")["Memory rows"] == "18" and t.row("1")["Handshakes in memory (ok/failed)"] == "n/a"
    assert t.row("2")["Experiences"] == "18" and t.row("2")["Handshakes in memory (ok/failed)"] == "3/5"
    assert t.row("2")["Draws per row"] == "1.39"
    assert t.row("2")["gray TD loss"] == "0.2500" and t.row("2")["depth mean max-Q"] == "8.0000"


def test_evaluation_table_and_undefined_ratios(tmp_path):
    root = make_campaign(tmp_path / "c", days=2)
    write_evaluate(root, 1, 0.625, None, 0.5, 0, 0)
    t = evaluation_table(read_run(root))
    r = t.row("1")
    assert (r["Accuracy"], r["TPR"], r["FPR"]) == ("0.625", "n/a", "0.500")
    assert r["Handshake ratio"] == "n/a" and r["Handshakes (success/attempts)"] == "0/0"
    assert t.row("2")["Accuracy"] == "pending"


def test_ranking_table_reads_each_stream_and_the_fusion(tmp_path):
    root = make_campaign(tmp_path / "c", days=3)
    write_evaluate(root, 1, 0.5, 0.0, 0.0, 0, 0)  # evaluated before the ranking was recorded
    write_evaluate(root, 2, 0.5, 0.0, 0.0, 0, 0)
    m = root / "day_02" / "evaluate" / "metrics.json"
    metrics = json.loads(m.read_text())
    metrics["test"]["depth"]["handshake_ranking"] = {"auc": 0.8125, "margin_acceptable": -0.125,
                                                     "margin_other": -0.5, "offer_precision": 0.375}
    # evaluated before offer_precision was recorded
    metrics["test"]["fused"]["handshake_ranking"] = {"auc": 0.5, "margin_acceptable": None, "margin_other": -0.25}
    m.write_text(json.dumps(metrics))
    t = ranking_table(read_run(root))
    assert t.columns[:5] == ["Day", "gray AUC", "gray margin (acceptable)", "gray margin (other)",
                             "gray precision at TPR 0.5"]
    assert t.columns[-4:] == ["fused AUC", "fused margin (acceptable)", "fused margin (other)",
                              "fused precision at TPR 0.5"]
    r = t.row("2")
    assert (r["depth AUC"], r["depth margin (acceptable)"], r["depth margin (other)"],
            r["depth precision at TPR 0.5"]) == ("0.812", "-0.125", "-0.500", "0.375")
    assert (r["fused AUC"], r["fused margin (acceptable)"], r["gray AUC"]) == ("0.500", "n/a", "n/a")
    assert r["fused precision at TPR 0.5"] == "n/a"
    assert t.row("1")["depth AUC"] == "n/a" and t.row("3")["gray AUC"] == "pending"


def test_per_label_by_hand():
    """Six steps of three labels: S:S (hand held out) twice, W:W (only wait) three times, L+H:H once."""
    from mdarqn_cli.evaluation.metrics import label_key, label_words, per_label

    acceptable = [[3], [0], [0], [1, 2], [3], [0]]
    best = [3, 0, 0, 2, 3, 0]
    chosen = [3, 2, 0, 1, 2, 2]
    r = per_label(chosen, acceptable, best)
    assert list(r) == ["S:S", "W:W", "L+H:H"]
    assert r["S:S"] == {"steps": 2, "accuracy": 0.5, "actions": [0, 0, 1, 1]}
    assert r["W:W"] == {"steps": 3, "accuracy": pytest.approx(1 / 3), "actions": [1, 0, 2, 0]}
    assert r["L+H:H"] == {"steps": 1, "accuracy": 1.0, "actions": [0, 1, 0, 0]}
    assert label_key([1, 0], 0) == "W+L:W" and label_key([2, 1], 1) == "L+H:L"
    assert label_words("W+L:W") == "wait or look (wait best)" and label_words("W:W") == "only wait"
    with pytest.raises(ValueError):
        label_key([0, 1], 3)
    with pytest.raises(ValueError):
        per_label(chosen[:5], acceptable, best)


def test_label_table_and_the_verdict_name_the_label_that_holds_accuracy_down(tmp_path):
    """Day 2 is right on both hand-held-out steps and on 1 of 4 wait-only steps (waving at 3): its 3 wrong steps
    are the wait-only ones. Day 1 was evaluated before the accuracy per label was recorded."""
    from mdarqn_cli.report.summary import weakest_label
    from mdarqn_cli.report.tables import label_table

    root = make_campaign(tmp_path / "c", days=3)
    write_evaluate(root, 1, 0.5, 0.0, 0.0, 0, 0)
    write_evaluate(root, 2, 0.625, 1.0, 0.0, 0, 0)
    m = root / "day_02" / "evaluate" / "metrics.json"
    metrics = json.loads(m.read_text())
    metrics["test"]["fused"]["per_label"] = {
        "W:W": {"steps": 4, "accuracy": 0.25, "actions": [1, 0, 3, 0]},
        "S:S": {"steps": 2, "accuracy": 1.0, "actions": [0, 0, 0, 2]},
        "L+H:H": {"steps": 2, "accuracy": 0.5, "actions": [1, 0, 1, 0]}}
    m.write_text(json.dumps(metrics))
    run = read_run(root)
    t = label_table(run)
    assert t.columns == ["Day", "S:S (2 steps)", "W:W (4 steps)", "L+H:H (2 steps)"]
    assert t.row("2")["W:W (4 steps)"] == "0.250, H 75 %" and t.row("2")["S:S (2 steps)"] == "1.000, S 100 %"
    assert t.row("1")["W:W (4 steps)"] == "n/a" and t.row("3")["S:S (2 steps)"] == "pending"
    assert "W:W: 6 nobody to engage" in t.note and "W+L:W" not in t.note
    assert weakest_label(run) == ("most of day 2's wrong choices (3 of 4) are on steps labelled W:W, only wait: "
                                  "right at 0.250 of its 4 steps, where it chose wave at 75 %")
    metrics["test"]["fused"]["per_label"] = {"S:S": {"steps": 2, "accuracy": 1.0, "actions": [0, 0, 0, 2]}}
    m.write_text(json.dumps(metrics))
    assert weakest_label(read_run(root)) is None  # nothing wrong
    assert weakest_label(read_run(make_campaign(tmp_path / "old", days=1))) is None


def test_campaign_report_page_references_only_files_that_exist(tmp_path):
    root = make_campaign(tmp_path / "c", days=2)
    full_day(root, 1, 0.5)
    full_day(root, 2, 0.75, overlays=[panel(3, 2, 2, [1, 2], True), panel(5, 3, 0, [0], False)])
    page = report(root)
    assert page == root / "report" / "index.html"
    html = page.read_text()
    refs = referenced_files(html)
    assert "attention/day_02_test_0003.png" in refs and "attention/day_02_test_0005.png" in refs
    for ref in refs:
        assert (page.parent / ref).is_file(), ref
    for ref in md_images((page.parent / "index.md").read_text()):
        assert (page.parent / ref).is_file(), ref
    assert "<script" not in html and "http://" not in html and "https://" not in html
    assert "chosen wave, oracle wave" in html and "chosen handshake, oracle wait" in html
    assert html.index("day_02_test_0003.png") < html.index("day_02_test_0005.png")  # successes first


def test_in_progress_campaign_reports_pending_days(tmp_path):
    root = make_campaign(tmp_path / "c", days=3)
    full_day(root, 1, 0.5)
    write_collect(root, 2, 10, [0, 0, 5, 5], 2, 3, 0.5)
    write_simple_stages(root, 2)
    (root / "day_02" / "learn.partial").mkdir()
    (root / "day_02" / "learn.partial" / "metrics.jsonl").write_text('{"update": 1, "gray": {"td_lo')  # torn
    page = report_campaign(root)
    md = (page.parent / "index.md").read_text()
    run = read_run(root)
    assert [d.states["learn"] for d in run.days] == ["done", "in progress", "pending"]
    lt = learning_table(run)
    assert lt.row("2")["Updates"] == "in progress" and lt.row("3")["Updates"] == "pending"
    assert evaluation_table(run).row("2")["Accuracy"] == "pending"
    assert "| 2 | in progress (learn) |" in md and "| 3 | pending |" in md


def test_a_failed_stage_shows_as_failed_until_it_is_restarted(tmp_path):
    root = make_campaign(tmp_path / "c", days=2)
    write_collect(root, 1, 10, [1, 2, 3, 4], 1, 3, 0.2)
    (root / "day_01" / "augment.partial").mkdir(parents=True)
    ev = [{"event": "stage_started", "day": 1, "stage": "augment"},
          {"event": "stage_failed", "day": 1, "stage": "augment", "error": "boom"}]
    (root / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in ev) + '{"event": "sta')
    run = read_run(root)
    assert run.days[0].states["augment"] == "failed"
    assert 'class="failed"' in report(root).read_text()
    with open(root / "events.jsonl", "a") as f:
        f.write("\n" + json.dumps({"event": "stage_started", "day": 1, "stage": "augment"}) + "\n")
    assert read_run(root).days[0].states["augment"] == "in progress"


def test_fresh_campaign_with_nothing_done_reports(tmp_path):
    root = make_campaign(tmp_path / "c", days=14)
    page = report(root, out=tmp_path / "elsewhere")
    assert page == tmp_path / "elsewhere" / "index.html"
    for ref in referenced_files(page.read_text()):
        assert (page.parent / ref).is_file(), ref
    assert "No evaluate stage done yet." in page.read_text()


def test_out_inside_a_campaigns_stage_folders_is_refused(tmp_path):
    root = make_campaign(tmp_path / "c", days=1)
    full_day(root, 1, 0.5, overlays=[panel(0, 1, 1, [1], True)])
    for bad in (root, root / "day_01" / "evaluate"):
        with pytest.raises(UserError):
            report(root, out=bad)
    assert (root / "day_01" / "evaluate" / "attention" / "test_0000.png").is_file()
    assert report(root, out=root / "report").is_file()


def test_single_stream_mdqn_campaign(tmp_path):
    root = make_campaign(tmp_path / "c", days=1, model="mdqn", streams=("depth",))
    full_day(root, 1, 0.5, streams=("depth",), overlays=[panel(0, 1, 1, [1], True)])
    page = report(root)
    lt = learning_table(read_run(root))
    assert lt.columns == ["Day", "Updates", "Memory rows", "Experiences", "Handshakes in memory (ok/failed)",
                          "Draws per row", "depth TD loss", "depth mean max-Q"]
    assert "depth accuracy" in evaluation_table(read_run(root)).columns
    assert "gray accuracy" not in evaluation_table(read_run(root)).columns
    assert "no attention map" in page.read_text()


def test_report_of_a_path_that_is_neither_is_a_user_error(tmp_path):
    with pytest.raises(UserError):
        report(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(UserError):
        report(tmp_path / "empty")


def test_cli_bad_path_is_one_line_and_exit_2(tmp_path):
    p = subprocess.run([sys.executable, "-m", "mdarqn_cli", "report", str(tmp_path / "nope")], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


# ------------------------------------------------------------------------------------ a sweep

def make_sweep(tmp_path: Path) -> Path:
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    (sweep / "sweep.yaml").write_text("not: needed\n")
    # MDARQN(Aug), 3 seeds; day 2 is the last evaluated day (day 1's numbers must not count)
    for seed, (acc, tpr, fpr, hs) in enumerate([(0.8, 0.6, 0.1, (3, 4)), (0.9, 0.7, 0.2, (1, 2)),
                                                 (0.7, 0.8, 0.3, (0, 0))]):
        r = make_campaign(sweep / f"aug_s{seed}", days=2, seed=seed)
        full_day(r, 1, 0.1, tpr=0.0, fpr=0.9)
        full_day(r, 2, acc, tpr=tpr, fpr=fpr, hs=hs)
    for seed, acc in enumerate([0.5, 0.7]):
        r = make_campaign(sweep / f"mdqn_s{seed}", days=2, model="mdqn", seed=seed)
        full_day(r, 1, acc if seed == 0 else 0.2)
        if seed == 1:
            full_day(r, 2, acc)  # seed 0 is still on day 2: its day 1 counts
    r = make_campaign(sweep / "noaug_s0", days=2, augment=False)
    full_day(r, 1, 0.75)
    make_campaign(sweep / "noaug_s1", days=2, augment=False, seed=1)  # not started: no row value
    return sweep


def test_table1_mean_and_sample_std_over_seeds_beside_the_paper(tmp_path):
    sweep = make_sweep(tmp_path)
    members = [read_run(d) for d in sorted(sweep.iterdir()) if d.is_dir()]
    t = table1(members)
    assert [r[0] for r in t.rows] == ["MDARQN(Aug)", "MDARQN", "MDQN"]
    aug = t.row("MDARQN(Aug)")
    assert aug["Seeds (n)"] == "3" and aug["Evaluated day"] == "2"
    assert aug["Accuracy"] == "0.800 ± 0.100"  # mean(0.8, 0.9, 0.7), sqrt(0.02 / 2)
    assert aug["TPR"] == "0.700 ± 0.100"
    assert aug["FPR"] == "0.200 ± 0.100"
    assert aug["Handshake ratio"] == "0.625 ± 0.177 (n=2)"  # 3/4 and 1/2; the third seed never tried
    assert aug["Handshake ratio (paper)"] == "0.74"
    mdqn = t.row("MDQN")
    assert mdqn["Accuracy"] == f"0.600 ± {math.sqrt(0.02):.3f}" and mdqn["Seeds (n)"] == "2"
    assert mdqn["Handshake ratio (paper)"] == "0.48" and mdqn["Evaluated day"] == "1-2"
    noaug = t.row("MDARQN")
    assert noaug["Seeds (n)"] == "1" and noaug["Accuracy"] == "0.750"


def test_the_sweep_report_states_the_ordering_found_beside_the_papers(tmp_path):
    """Issue 11 item 6: the rows ranked by mean accuracy (0.8, 0.75, 0.6 as hand-computed above) and by live
    handshake ratio, next to the paper's ranking of the same rows (Table I: 0.953 > 0.952 > 0.913)."""
    sweep = make_sweep(tmp_path)
    members = [read_run(d) for d in sorted(sweep.iterdir()) if d.is_dir()]
    text = ordering(members)
    assert text.startswith("Accuracy: found MDARQN(Aug) 0.800 > MDARQN 0.750 > MDQN 0.600; "
                           "the paper MDQN 0.953 > MDARQN(Aug) 0.952 > MDARQN 0.913.")
    assert "Handshake ratio: found " in text and "the paper MDARQN(Aug) 0.740 > MDQN 0.480." in text
    assert "Ordering. Accuracy: found MDARQN(Aug) 0.800" in report_sweep(sweep).read_text()
    assert ordering(members[:1]) is None  # one row: nothing to order


def write_testset(run: Path, acceptable: list[list[int]], ceiling: float, ties: float | None = None) -> None:
    """A real test-set log (MCAP) whose oracle labels are `acceptable`, and its DONE.json with the ceiling."""
    from mdarqn_cli.data.logs import InteractionLogWriter

    (run / "testset").mkdir(parents=True, exist_ok=True)
    with InteractionLogWriter(run / "testset" / "testset.mcap", {"campaign": "t"}) as w:
        for i, acc in enumerate(acceptable):
            rec = {"day": 0, "step": i, "episode": 0, "action": 0, "greedy": False, "reward": 0.0, "epsilon": 1.0,
                   "oracle": {"acceptable": acc, "best": acc[0]}, "rewards": [0.0] * 4, "handshake": None,
                   "logged_only": False}
            w.write_step(rec, np.zeros((8, 240, 320), np.uint8), np.zeros((8, 240, 320), np.uint16))
    c = {"accuracy": ceiling} if ties is None else {"accuracy": ceiling, "reward_ties": {"accuracy": ties}}
    (run / "testset" / "DONE.json").write_text(json.dumps({"metrics": {"ceiling": c}}))


def test_the_sweep_report_puts_the_baselines_beside_table1(tmp_path):
    """A result counts only beside its baselines: the best constant action, always-wait and the ceiling on the
    members' test set. Labels W, W/L, L/H, L: always-wait 2/4, always-look 3/4 (hand-counted)."""
    sweep = make_sweep(tmp_path)
    for name in ("aug_s0", "mdqn_s0"):
        write_testset(sweep / name, [[0], [0, 1], [1, 2], [1]], 0.97)
    md = report_sweep(sweep).with_suffix(".md").read_text()
    assert ("Baselines. Accuracy on the members' test set: best constant (L look) 0.750, always-wait 0.500, "
            "ceiling 0.970.") in md
    write_testset(sweep / "mdqn_s0", [[0], [0], [0], [1]], 0.9, ties=0.6)  # another test set: named apart
    md = report_sweep(sweep).with_suffix(".md").read_text()
    assert ("best constant (W wait) 0.750, always-wait 0.750, ceiling 0.900 (0.600 with the reward's ties at "
            "random) (mdqn_s0)") in md
    assert "best constant (L look) 0.750, always-wait 0.500, ceiling 0.970 (aug_s0)" in md


def test_sweep_report_has_table1_and_no_fig5_without_penalties(tmp_path):
    sweep = make_sweep(tmp_path)
    page = report(sweep)
    html = page.read_text()
    assert page == sweep / "report" / "index.html"
    assert "Table I" in html and "Fig. 5" not in html
    for ref in referenced_files(html):
        assert (page.parent / ref).is_file(), ref
    assert "noaug_s1" in html  # a member not started is listed, not a crash


def test_fig5_groups_members_by_failure_penalty(tmp_path):
    sweep = tmp_path / "pen"
    sweep.mkdir()
    for pen, seed, acc in [(0.0, 0, 0.6), (0.0, 1, 0.8), (0.5, 0, 0.9), (1.0, 0, 0.4)]:
        r = make_campaign(sweep / f"p{pen:g}_s{seed}", days=1, penalty=pen, seed=seed)
        full_day(r, 1, acc)
    members = [read_run(d) for d in sorted(sweep.iterdir())]
    groups = penalty_groups(members)
    assert groups == {"MDARQN(Aug)": {0.0: [0.6, 0.8], 0.5: [0.9], 1.0: [0.4]}}
    pt = penalty_table(groups)
    assert pt.columns == ["Model", "penalty 0", "penalty 0.5", "penalty 1"]
    assert pt.row("MDARQN(Aug)")["penalty 0"] == f"0.700 ± {math.sqrt(0.02):.3f} (n=2)"
    t1 = table1(members)
    assert [r[0] for r in t1.rows] == ["MDARQN(Aug) (penalty 0)", "MDARQN(Aug) (penalty 0.5)",
                                       "MDARQN(Aug) (penalty 1)"]
    page = report_sweep(sweep)
    assert (page.parent / "fig5_penalty.png").is_file() and "Fig. 5" in page.read_text()


# ------------------------------------------------------------------------------------ a real campaign

@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("MDARQN_SLOW") != "1",
                    reason="runs a real one-day smoke campaign (1-2 minutes on 2 cores): set MDARQN_SLOW=1")
def test_report_of_a_real_smoke_campaign(tmp_path):
    from mdarqn_cli.config import resolve
    from mdarqn_cli.protocol.campaign import Campaign

    cfg = resolve(ROOT / "experiments" / "smoke.yaml", ["days=1"])
    c = Campaign.new(tmp_path / "smoke", cfg)
    c.quiet = True
    c.resume()
    page = report(tmp_path / "smoke")
    run = read_run(tmp_path / "smoke")
    summary = json.loads((tmp_path / "smoke" / "day_01" / "collect" / "summary.json").read_text())
    assert collection_table(run).row("1")["Steps"] == str(summary["steps"]) == str(cfg.steps_on(1))
    hv = summary["hands_in_view"]  # the simulated log holds the volunteers' labels
    assert hv["taken"] <= min(hv["offered"], summary["handshake_success"]) and hv["offered"] <= summary["actions"][3]
    assert hv["offered"] <= hv["steps"] <= summary["steps"]
    metrics = json.loads((tmp_path / "smoke" / "day_01" / "evaluate" / "metrics.json").read_text())
    acc = metrics["test"]["fused"]["accuracy"]
    assert evaluation_table(run).row("1")["Accuracy"] == (f"{acc:.3f}" if acc is not None else "n/a")
    assert_ranking_agrees_with_greedy(metrics["test"])
    assert_per_label_agrees_with_table1(metrics["test"])
    assert_gesture_ranking_agrees_with_labels(metrics["test"])
    assert_reward_ties_agree(tmp_path / "smoke")
    assert "Handshake ranking per day" in page.read_text() and "Accuracy per label" in page.read_text()
    assert "Gesture ranking per day" in page.read_text()
    html = page.read_text()
    for ref in referenced_files(html):
        assert (page.parent / ref).is_file(), ref
    assert len(re.findall(r'src="attention/', html)) == len(metrics["overlays"])


def test_table1_paper_columns_carry_the_whole_of_table1(tmp_path):
    """Issue 11 item 7 / issue 14: the paper's Table I (section VI, percent there, shares here) in every cell
    it reports; only MDARQN's handshake ratio, which the paper does not give, is n/a."""
    t = table1([read_run(d) for d in sorted(make_sweep(tmp_path).iterdir()) if d.is_dir()])
    paper = {r: {k: t.row(r)[f"{k} (paper)"] for k in ("Accuracy", "TPR", "FPR", "Handshake ratio")}
             for r in ("MDARQN(Aug)", "MDARQN", "MDQN")}
    assert paper["MDARQN(Aug)"] == {"Accuracy": "0.952", "TPR": "0.905", "FPR": "0.0315", "Handshake ratio": "0.74"}
    assert paper["MDARQN"] == {"Accuracy": "0.913", "TPR": "0.827", "FPR": "0.0577", "Handshake ratio": "n/a"}
    assert paper["MDQN"] == {"Accuracy": "0.953", "TPR": "0.907", "FPR": "0.0309", "Handshake ratio": "0.48"}


def test_the_summary_names_every_deviation_of_paper_sim():
    """experiments/paper-sim.yaml departs from the paper four ways; the summary says each, paper.yaml none."""
    from mdarqn_cli.config import resolve
    from mdarqn_cli.report.rundata import RunData
    from mdarqn_cli.report.summary import paper_setting_differences

    def run(name: str, *sets: str) -> RunData:
        return RunData(root=Path(name), config=resolve(name, overrides=list(sets)).to_dict(), days=[])

    assert paper_setting_differences(run("paper")) == []
    assert paper_setting_differences(run("paper-sim")) == ["penalty 1", "optimizer adam",
                                                           "a replay memory of 14,000 experiences",
                                                           "gestures cost the learner 0.02"]
    assert paper_setting_differences(run("paper", "agent.loss_steps=last")) == ["loss on step 8 only"]
    assert paper_setting_differences(run("paper", "learn.target_sync_every=40")) == ["target copied every 40 updates"]
    assert paper_setting_differences(run("paper", "learn.gesture_cost=0.03")) == ["gestures cost the learner 0.03"]
    assert paper_setting_differences(run("paper", "learn.n_step=4")) == ["4-step returns"]
    assert paper_setting_differences(run("paper", "learn.n_step=4", "learn.n_step_cut=exploratory")) == [
        "4-step returns cut at exploration"]
    assert paper_setting_differences(run("paper", "learn.replay_capacity=14000")) == [
        "a replay memory of 14,000 experiences"]
    assert paper_setting_differences(run("paper", "learn.replay_capacity=420")) == []  # scaled down, as quick's
    assert paper_setting_differences(run("paper", "augment.mirror=false")) == ["augmentation without the mirror"]
    assert paper_setting_differences(run("paper", "augment.max_shift=10")) == ["crops within 10 px of the centre"]
    # without augmentation (an ablation, named elsewhere) there are no crops to keep near the centre
    assert paper_setting_differences(run("paper", "augment.max_shift=10", "augment.enabled=false")) == []


def test_the_report_header_names_a_world_dressed_alike():
    """`env.sim.dressed_alike` changes what the grey camera shows, so a report of such a campaign says so in its
    setting line; the default world's line does not mention it."""
    from mdarqn_cli.config import resolve
    from mdarqn_cli.report.build import setting_line
    from mdarqn_cli.report.rundata import RunData

    def line(*sets: str) -> str:
        return setting_line(RunData(root=Path("x"), config=resolve("quick", overrides=list(sets)).to_dict(), days=[]))

    assert line().endswith("env sim")
    assert "dressed alike" not in line()
    assert line("env.sim.dressed_alike=true").endswith(
        "env sim with everyone dressed alike (env.sim.dressed_alike, a diagnostic world)")


def test_signs_table_marks_a_blind_day_and_a_saturated_lstm():
    """Issue 11: a stalled learner must be obvious in the report. Day medians of the logged signs, by hand:
    day 1 varies across states (0.05 against 0.1 across actions) with 10 % of its gates saturated; day 2 is
    blind (0.001 < 0.1 x 0.4) with 60 % saturated (> 30 %) and waves at every test step."""
    from types import SimpleNamespace

    from mdarqn_cli.report.learning import signs_table

    def curve(state, action, saturation):
        # three updates whose medians are the middle values
        return [{"update": i, "depth": {"q_state_spread": state * k, "q_action_spread": action,
                                         "attention_entropy": 3.0, "lstm_saturation": saturation * k,
                                         "feature_scale": 2.0 * k, "update_ratio": {"trunk.0": 1e-3}}}
                for i, k in enumerate((0.5, 1.0, 3.0), start=1)]

    days = [SimpleNamespace(day=1, learn_curve=curve(0.05, 0.1, 0.1), evaluate=None),
            SimpleNamespace(day=2, learn_curve=curve(0.001, 0.4, 0.6),
                            evaluate={"test": {"fused": {"actions": [0, 0, 300, 0]}}})]
    table = signs_table(SimpleNamespace(days=days, streams=["depth"]))
    col = {name: i for i, name in enumerate(table.columns)}
    one, two = table.rows
    assert one[col["LSTM gates saturated"]] == "10 %" and one[col["|z|"]] == "2.000"
    assert one[col["Sign"]] == "states differ"
    assert two[col["LSTM gates saturated"]] == "60 %"
    assert two[col["Sign"]] == "blind (constant Q); LSTM saturated; one action (H)"


def test_learning_verdict_against_the_best_constant_and_day_1(tmp_path):
    """The newcomer's sentence (issue 11 item 4). Labels W, W/L, L/H, L: always-look scores 3/4 (hand-counted).
    A last day at 0.875 is +0.125 over it and +0.375 over day 1's 0.5: learned. A last day at 0.8 (+0.05) is not,
    and three days at 0.5 playing one action are flagged as such."""
    from types import SimpleNamespace

    from mdarqn_cli.evaluation.baselines import test_set_baselines
    from mdarqn_cli.report.summary import learning_verdict as verdict_of

    write_testset(tmp_path, [[0], [0, 1], [1, 2], [1]], 0.97)
    base = test_set_baselines(tmp_path / "testset" / "testset.mcap")

    def learning_verdict(r):
        return verdict_of(r, base)

    def run(*days):
        recs = [SimpleNamespace(day=d, evaluate={"test": {"fused": {"accuracy": a, "actions": acts}}})
                for d, (a, acts) in enumerate(days, start=1)]
        return SimpleNamespace(root=tmp_path, days=recs)

    text = learning_verdict(run((0.5, [4, 0, 0, 0]), (0.875, [1, 2, 1, 0])))
    assert text == ("Learned: day 2's accuracy 0.875 is +0.125 against the best constant action (L look, 0.750) "
                    "and +0.375 against day 1.")
    text = learning_verdict(run((0.5, [4, 0, 0, 0]), (0.8, [1, 2, 1, 0])))
    assert text.startswith("Not learned at this scale: day 2's accuracy 0.800 is +0.050 against")
    text = learning_verdict(run(*[(0.5, [0, 4, 0, 0])] * 3))
    assert "-0.250 against the best constant action" in text and "+0.000 against day 1" in text
    assert "the same accuracy on all 3 evaluated days; one greedy action on 3 of 3 days." in text
    # what the streams learnt of the handshake cue, policy aside: the best stream's AUC on the first and last day
    # that recorded it, and whether the held-out hands are still below the greedy threshold
    cue = run(*[(0.5, [0, 4, 0, 0])] * 3)
    rank = {1: None, 2: ({"auc": 0.5, "margin_acceptable": -0.5}, {"auc": 0.625, "margin_acceptable": -0.25}),
            3: ({"auc": 0.75, "margin_acceptable": 0.125}, {"auc": 0.875, "margin_acceptable": -0.125})}
    for rec in cue.days:
        if rank[rec.day]:
            rec.evaluate["test"]["gray"] = {"handshake_ranking": rank[rec.day][0]}
            rec.evaluate["test"]["depth"] = {"handshake_ranking": rank[rec.day][1]}
    text = learning_verdict(cue)
    assert ("the handshake cue (the best stream's handshake AUC, 0.5 blind): 0.875 (depth) on day 3 against 0.625 "
            "(depth) on day 2, below the greedy threshold where a hand is held out (median margin -0.12).") in text
    assert learning_verdict(SimpleNamespace(root=tmp_path, days=[])) is None


def test_handshake_cue_says_whether_its_hands_would_pay():
    """The cue's clause weighs the best stream's precision at TPR 1/2 against the share at which a handshake pays
    (penalty 1, the world's 0.92 / 0.04: (0.5 - 0.04) / 0.88 = 0.523). 0.3 < 0.523: keeping the hand back is right
    (the cue is short); 0.8 with a negative margin: the values hold it back; a recorded world states no outcomes, so
    no share is named."""
    from types import SimpleNamespace

    from mdarqn_cli.report.rundata import RunData
    from mdarqn_cli.report.summary import handshake_cue

    def run(precision, margin, kind="sim", penalty=1.0):
        rank = {"auc": 0.75, "margin_acceptable": margin, "offer_precision": precision}
        days = [SimpleNamespace(day=1, evaluate={"test": {"fused": {}, "depth": {"handshake_ranking": rank}}})]
        return RunData(root=Path("r"), config={"env": {"kind": kind, "sim": {}},
                                               "reward": {"failure_penalty": penalty}}, days=days)

    short = handshake_cue(run(0.3, -0.5))
    assert short.endswith("were it to offer a hand at the 50% of ready steps it ranks highest, 0.300 of its offers "
                          "would meet a ready person (a handshake pays above 0.523 at penalty 1): for what this "
                          "stream sees, keeping its hand back is right; the cue is short, not the threshold"), short
    held = handshake_cue(run(0.8, -0.5))
    assert held.endswith("(a handshake pays above 0.523 at penalty 1): sharp enough to pay, so its values, not the "
                         "cue, hold the hand back"), held
    assert handshake_cue(run(0.8, 0.25)).endswith("(a handshake pays above 0.523 at penalty 1)")
    # the paper's penalty: (1/11 - 0.04) / 0.88 = 0.058
    assert "(a handshake pays above 0.058 at penalty 0.1)" in handshake_cue(run(0.3, -0.5, penalty=0.1))
    recorded = handshake_cue(run(0.3, -0.5, kind="recorded"))
    assert recorded.endswith("0.300 of its offers would meet a ready person"), recorded


def test_learning_verdict_names_a_fusion_that_vetoes_a_stream(tmp_path):
    """A stream alone offers a hand at 0.8 of the ready steps and the fused policy at none: the verdict says the
    fusion vetoes it and names the other stream's AUC. Fused at 0.5 (over half of 0.8), a stream at 0.25 (under
    `VETO_TPR`), or one stream only: no such clause. Only the last day that scored the streams counts."""
    from types import SimpleNamespace

    from mdarqn_cli.evaluation.baselines import test_set_baselines
    from mdarqn_cli.report.summary import fusion_veto, learning_verdict

    write_testset(tmp_path, [[0], [0, 1], [1, 2], [1]], 0.97)
    base = test_set_baselines(tmp_path / "testset" / "testset.mcap")

    def run(*days):
        recs = []
        for d, (fused_tpr, gray_tpr, depth_tpr) in enumerate(days, start=1):
            test = {"fused": {"accuracy": 0.5, "actions": [2, 2, 0, 0], "tpr": fused_tpr}}
            if gray_tpr is not None:
                test["gray"] = {"tpr": gray_tpr, "fpr": 0.0, "handshake_ranking": {"auc": 0.45}}
            if depth_tpr is not None:
                test["depth"] = {"tpr": depth_tpr, "fpr": 0.25}
            recs.append(SimpleNamespace(day=d, evaluate={"test": test}))
        return SimpleNamespace(root=tmp_path, days=recs)

    vetoed = run((0.5, 0.0, 0.5), (0.0, 0.0, 0.8))
    clause = ("the fusion vetoes the depth stream's handshakes: on day 2 it alone offers a hand at 0.800 of the "
              "ready steps (FPR 0.250), the fused policy at 0.000, outweighed by gray (handshake AUC 0.450)")
    assert fusion_veto(vetoed) == clause
    assert clause in learning_verdict(vetoed, base)
    assert fusion_veto(run((0.0, 0.0, 0.8), (0.5, 0.0, 0.8))) is None  # the last day's fusion keeps over half
    assert fusion_veto(run((0.0, 0.0, 0.25),)) is None
    assert fusion_veto(run((0.0, None, 0.8),)) is None
    assert fusion_veto(run((0.39, 0.0, 0.8),)) is not None and fusion_veto(run((0.4, 0.0, 0.8),)) is None
