"""The probe's training-set fit (`env probe`'s `train_fit`): which steps it scores and how it words the fit, by hand."""

import numpy as np

from mdarqn_cli.evaluation.probe import FIT_STEPS, ProbeData, fit_subset, fit_verdict, take


def test_fit_verdict_names_underfitting_and_overfitting_by_their_definitions():
    assert fit_verdict(0.80, 0.78).startswith("underfits: 0.800 on its own training steps, below the target 0.85")
    assert "overfits" not in fit_verdict(0.80, 0.78)  # a gap of 0.02
    assert fit_verdict(0.95, 0.80) == "overfits: 0.950 on training steps against 0.800 held out"
    both = fit_verdict(0.80, 0.65)  # below the target and 0.15 above held out
    assert both.startswith("underfits") and "; overfits: 0.800 on training steps against 0.650 held out" in both
    assert fit_verdict(0.90, 0.85) == "neither: 0.900 on training steps, 0.850 held out"
    assert fit_verdict(0.86, 0.76).startswith("overfits")  # the gap of 0.1 itself counts
    assert fit_verdict(None, 0.5) == "not measured" and fit_verdict(0.9, None) == "not measured"


def test_fit_subset_takes_all_of_few_steps_and_a_seeded_sample_of_many():
    assert fit_subset(32, seed=0).tolist() == list(range(32))
    assert fit_subset(FIT_STEPS, seed=0).tolist() == list(range(FIT_STEPS))
    a, b, c = fit_subset(2400, seed=0), fit_subset(2400, seed=0), fit_subset(2400, seed=1)
    assert len(a) == FIT_STEPS == len(set(a.tolist())) and np.all(np.diff(a) > 0)
    assert a.min() >= 0 and a.max() < 2400
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_take_keeps_each_step_s_frames_and_labels_together():
    frames = {"depth": np.arange(5)[:, None, None, None] * np.ones((5, 8, 2, 2), np.uint16)}
    data = ProbeData(frames=frames, best=np.array([0, 1, 2, 3, 0]), acceptable=[[0], [1, 2], [2], [3], [0, 1]],
                     rule=np.array([6, 4, 3, 1, 5]))
    sub = take(data, np.array([1, 3]))
    assert sub.frames["depth"][:, 0, 0, 0].tolist() == [1, 3]
    assert sub.best.tolist() == [1, 3] and sub.acceptable == [[1, 2], [3]] and sub.rule.tolist() == [4, 1]
    assert sub.action is None and sub.success is None


def test_targets_names_each_missed_target_by_the_issue_s_thresholds():
    from mdarqn_cli.evaluation.probe import targets

    assert targets(0.90, 0.85, 0.04, best_constant=0.60) == {"met": True, "missed": []}
    assert targets(0.85, 0.80, 0.05, best_constant=0.60)["met"]  # each threshold itself is met
    r = targets(0.703, 0.745, 0.073, best_constant=0.51)  # the probe's defaults, 2026-12-20
    assert not r["met"] and r["missed"] == ["accuracy 0.703 < 0.85", "TPR 0.745 < 0.8", "FPR 0.073 > 0.05",
                                            "+0.193 over the best constant action < +0.25"]
    assert targets(0.90, 0.9, 0.01, best_constant=0.70)["missed"] == ["+0.200 over the best constant action < +0.25"]
    assert targets(0.90, None, 0.01, best_constant=0.5)["missed"] == ["TPR n/a < 0.8"]  # no hand held out
