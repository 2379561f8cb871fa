"""The gesture labels' ranking (issue 11): whether a stream's look and wave values lead waiting's where the gesture is
right against where only waiting is (`evaluation.metrics.gesture_ranking`), its report table and the summary's
clause, checked against values computed by hand."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from test_report import make_campaign, write_evaluate

from mdarqn_cli.evaluation.metrics import gesture_ranking
from mdarqn_cli.report.rundata import read_run
from mdarqn_cli.report.summary import CONSTANT_LEAD_SPREAD, gesture_cue
from mdarqn_cli.report.tables import gesture_table

W, L, V, S = 0, 1, 2, 3


def test_gesture_ranking_by_hand():
    # rows W, L, V, S (eighths, so that the leads below are exact and the tie is one); leads look = L - W,
    # wave = V - W
    q = np.array([[0.125, 0.375, 0.0, 0.0],   # look or wave: look +1/4, wave -1/8
                  [0.25, 0.125, 0.375, 0.0],  # only wait: look -1/8, wave +1/8
                  [0.0, 0.5, 0.125, 0.0],     # wait or look: look +1/2, wave +1/8
                  [0.625, 0.0, 0.0, 1.0],     # only handshake: look -5/8, wave -5/8 (in the spread, not the AUC)
                  [0.375, 0.375, 0.25, 0.0]])  # only wait: look 0, wave -1/8
    acceptable = [[L, V], [W], [W, L], [S], [W]]
    r = gesture_ranking(q, acceptable)
    # look: right at rows 0, 2 (+1/4, +1/2) against only-wait rows 1, 4 (-1/8, 0): every pair ordered
    assert r["look"]["auc"] == 1.0
    assert r["look"]["lead_acceptable"] == 0.375 and r["look"]["lead_wait_only"] == -0.0625
    # look leads 1/4, -1/8, 1/2, -5/8, 0: mean 0
    assert r["look"]["lead_spread"] == pytest.approx(math.sqrt((1 / 16 + 1 / 64 + 1 / 4 + 25 / 64) / 5))
    # wave: right at row 0 (-1/8) against rows 1 (+1/8, above it) and 4 (-1/8, a tie): (0 + 1/2) / 2
    assert r["wave"]["auc"] == 0.25
    assert r["wave"]["lead_acceptable"] == -0.125 and r["wave"]["lead_wait_only"] == 0.0
    # wave leads -1/8, 1/8, 1/8, -5/8, -1/8: mean -1/8, squared deviations 0, 1/16, 1/16, 1/4, 0
    assert r["wave"]["lead_spread"] == pytest.approx(math.sqrt((1 / 16 + 1 / 16 + 1 / 4) / 5))


def test_values_that_are_waiting_s_less_a_constant_rank_nothing():
    base = np.array([0.25, 0.5, 0.75, 0.125, 0.375, 0.625])
    q = np.stack([base, base - 0.125, base - 0.125, base], axis=1)  # dyadic: the leads are exactly -0.125
    acceptable = [[L, V], [W], [W, L], [W], [V], [S]]
    r = gesture_ranking(q, acceptable)
    for g in ("look", "wave"):
        assert r[g]["auc"] == 0.5 and r[g]["lead_spread"] == 0.0
        assert r[g]["lead_acceptable"] == r[g]["lead_wait_only"] == -0.125


def test_gesture_ranking_without_either_kind_of_step_and_on_bad_input():
    q = np.array([[0.0, 0.5, 0.25, 0.0], [0.0, 0.25, 0.5, 0.0]])
    r = gesture_ranking(q, [[L], [L, V]])  # nobody where only waiting is right
    assert r["look"]["auc"] is None and r["look"]["lead_wait_only"] is None
    assert r["look"]["lead_acceptable"] == pytest.approx(0.375)
    assert gesture_ranking(np.zeros((0, 4)), [])["wave"] == {
        "auc": None, "lead_acceptable": None, "lead_wait_only": None, "lead_spread": None}
    with pytest.raises(ValueError):
        gesture_ranking(q, [[L]])


def _with_gestures(root, day, ranks):
    m = root / f"day_{day:02d}" / "evaluate" / "metrics.json"
    metrics = json.loads(m.read_text())
    for stream, r in ranks.items():
        metrics["test"][stream]["gesture_ranking"] = r
    m.write_text(json.dumps(metrics))


def _rank(auc, right, wait_only, spread):
    return {"auc": auc, "lead_acceptable": right, "lead_wait_only": wait_only, "lead_spread": spread}


def test_gesture_table_and_the_summary_name_a_stream_blind_to_what_a_gesture_earns(tmp_path):
    root = make_campaign(tmp_path / "c", days=3)
    write_evaluate(root, 1, 0.5, 0.0, 0.0, 0, 0)  # evaluated before the gesture ranking was recorded
    write_evaluate(root, 2, 0.5, 0.0, 0.0, 0, 0)
    flat = CONSTANT_LEAD_SPREAD / 4
    gray = {"look": _rank(0.5, -0.02, -0.02, flat), "wave": _rank(0.5, -0.02, -0.02, flat)}
    depth = {"look": _rank(0.75, 0.125, -0.25, 0.5), "wave": _rank(0.625, -0.5, -0.25, flat)}
    _with_gestures(root, 2, {"gray": gray, "depth": depth})
    run = read_run(root)
    t = gesture_table(run)
    assert t.columns[:4] == ["Day", "gray look AUC", "gray look lead (right / only wait)", "gray look lead spread"]
    assert len(t.columns) == 1 + 2 * 2 * 3
    r = t.row("2")
    assert (r["depth look AUC"], r["depth look lead (right / only wait)"], r["depth look lead spread"]) == (
        "0.750", "0.125 / -0.250", "0.500")
    assert r["gray wave lead (right / only wait)"] == "-0.020 / -0.020"
    assert t.row("1")["gray look AUC"] == "n/a" and t.row("3")["gray look AUC"] == "pending"
    cue = gesture_cue(run)
    # the best look AUC is the depth stream's; only the grey stream is flat in both gestures (depth's look varies)
    assert "0.750 (depth) on day 2" in cue
    assert "of the gray stream are waiting's shifted by a constant" in cue and "depth stream" not in cue
    assert f"gray {flat:.3f} / {flat:.3f}" in cue


def test_no_gesture_clause_for_campaigns_evaluated_before_it(tmp_path):
    root = make_campaign(tmp_path / "c", days=2)
    write_evaluate(root, 1, 0.5, 0.0, 0.0, 0, 0)
    assert gesture_cue(read_run(root)) is None
