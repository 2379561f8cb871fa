"""`mdarqn env dqn-probe` (issue 11): the handshake AUC and ranking (which the evaluate stage also reports) and
the day-1 rewards by hand; its augmentation cut by hand from whole frames, its initialisations against the
campaign's own day-1 networks, its mean over initialisations by hand; its CLI's refusals, and (slow) a small real
run through the CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from mdarqn_cli.config import resolve
from mdarqn_cli.evaluation.dqn_probe import day_one_rewards, init_seeds, mean_curve, plan_inputs, training_plan
from mdarqn_cli.evaluation.metrics import break_even_precision, handshake_auc, handshake_ranking, offer_precision
from mdarqn_cli.evaluation.probe import ProbeData, inputs

S = 3  # handshake


def test_handshake_auc_by_hand():
    # margins Q_S - max(others): 0.5, -0.25, 0.125, -0.25 (exact in binary) -> positives (steps 0, 1) against
    # negatives (2, 3): pairs (0,2) win, (0,3) win, (1,2) lose, (1,3) tie -> (1 + 1 + 0 + 0.5) / 4 = 0.625
    q = np.array([[0, 0.125, 0, 0.625], [0.5, 0, 0, 0.25], [0.25, 0, 0, 0.375], [0, 0.75, 0, 0.5]])
    acc = [[S], [2, S], [0], [1]]
    assert handshake_auc(q, acc) == pytest.approx(0.625)
    assert handshake_auc(q, [[S], [S], [S], [S]]) is None  # one class only
    # separating perfectly, and reversed
    assert handshake_auc(q[[0, 2]], [[S], [0]]) == 1.0
    assert handshake_auc(q[[0, 2]], [[0], [S]]) == 0.0


def test_handshake_ranking_by_hand():
    # the same four steps: margins 0.5, -0.25 (acceptable) and 0.125, -0.25 (not)
    q = np.array([[0, 0.125, 0, 0.625], [0.5, 0, 0, 0.25], [0.25, 0, 0, 0.375], [0, 0.75, 0, 0.5]])
    r = handshake_ranking(q, [[S], [2, S], [0], [1]])
    # at TPR 1/2 the threshold is the higher acceptable margin, 0.5, which only that step reaches: precision 1
    assert r == {"auc": pytest.approx(0.625), "margin_acceptable": pytest.approx(0.125),
                 "margin_other": pytest.approx(-0.0625), "offer_precision": 1.0}
    # a ranking learnt but not acted on: every margin below 0 (no greedy handshake), yet perfectly ordered
    q2 = np.array([[0, 0, 0, -0.25], [0, 0, 0, -0.5], [0, 0, 0, -1.0], [0, 0, 0, -0.75]])
    r2 = handshake_ranking(q2, [[S], [S], [0], [1, 2]])
    assert r2 == {"auc": 1.0, "margin_acceptable": pytest.approx(-0.375), "margin_other": pytest.approx(-0.875),
                  "offer_precision": 1.0}
    # one kind of step absent: no AUC, no median for the missing kind, no precision
    assert handshake_ranking(q2[:2], [[S], [S]]) == {"auc": None, "margin_acceptable": pytest.approx(-0.375),
                                                    "margin_other": None, "offer_precision": None}
    with pytest.raises(ValueError):
        handshake_ranking(q2, [[S]])


def test_offer_precision_by_hand():
    """Margins 3, 2, 1, 0 where a hand is ready and 2.5, 1.5, 0.5, -1 where not. At TPR 1/2 the threshold is the
    2nd ready margin, 2: offered 3, 2.5, 2, of which 2 ready (2/3); at 3/4 it is 1: 3, 2.5, 2, 1.5, 1 (3/5); at 1 it
    is 0: all but -1 (4/7). Ties at the threshold are all offered: ready 1, 1 and not-ready 1, 0 give 2/3."""
    ready = [True] * 4 + [False] * 4
    margin = np.array([3, 2, 1, 0, 2.5, 1.5, 0.5, -1])
    assert offer_precision(margin, ready) == pytest.approx(2 / 3)
    assert offer_precision(margin, ready, tpr=0.75) == pytest.approx(3 / 5)
    assert offer_precision(margin, ready, tpr=1.0) == pytest.approx(4 / 7)
    assert offer_precision(np.array([1.0, 1.0, 1.0, 0.0]), [True, True, False, False]) == pytest.approx(2 / 3)
    assert offer_precision(margin, [True] * 8) is None and offer_precision(margin, [False] * 8) is None
    for bad in (0.0, 1.5):
        with pytest.raises(ValueError):
            offer_precision(margin, ready, tpr=bad)
    with pytest.raises(ValueError):
        offer_precision(margin, ready[:4])


def test_break_even_precision_by_hand():
    """A handshake pays in immediate reward where its success p satisfies p - (1 - p) * penalty > 0, p > penalty /
    (1 + penalty). With ready 0.92 and other 0.04 (the simulated world's): penalty 1 needs p > 1/2, a share of
    ready offers (0.5 - 0.04) / 0.88 = 0.5227; the paper's 0.1 needs p > 1/11, (1/11 - 0.04) / 0.88 = 0.0579;
    penalty 0 pays everywhere (0); penalty 19 needs p > 0.95, beyond a ready person's 0.92 (None)."""
    assert break_even_precision(1.0, 0.92, 0.04) == pytest.approx(0.46 / 0.88)
    assert break_even_precision(0.1, 0.92, 0.04) == pytest.approx((1 / 11 - 0.04) / 0.88)
    assert break_even_precision(0.0, 0.92, 0.04) == 0.0
    assert break_even_precision(19.0, 0.92, 0.04) is None
    # at the break-even share the expected reward is 0
    prec = break_even_precision(1.0, 0.92, 0.04)
    p = prec * 0.92 + (1 - prec) * 0.04
    assert p - (1 - p) * 1.0 == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError):
        break_even_precision(1.0, 0.04, 0.92)


def test_day_one_rewards_follow_the_paper():
    data = ProbeData(frames={}, best=np.zeros(4, np.int64), acceptable=[[0]] * 4,
                     action=np.array([S, S, 0, 2]), success=np.array([True, False, False, False]))
    assert day_one_rewards(data, 0.1).tolist() == pytest.approx([1.0, -0.1, 0.0, 0.0])
    assert day_one_rewards(data, 1.0).tolist() == [1.0, -1.0, 0.0, 0.0]


def whole_frames(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Random whole 240x320 frames, 8 per step, as the simulator's observations carry them."""
    rng = np.random.default_rng(seed)
    return {"gray": rng.integers(0, 256, (n, 8, 240, 320), dtype=np.uint8),
            "depth": rng.integers(0, 6000, (n, 8, 240, 320), dtype=np.uint16)}


def test_the_probe_augments_its_steps_as_the_campaign_does():
    n = 3
    frames = whole_frames(n)
    plan = training_plan(resolve("paper"), n, np.random.default_rng(5))
    # paper V-E: two rows per step, a random crop and a mirrored random crop, boxes inside the frame
    assert plan.step.tolist() == [0, 0, 1, 1, 2, 2] and plan.mirror.tolist() == [False, True] * 3
    assert plan.x0.max() <= 320 - 198 and plan.y0.max() <= 240 - 198
    x = plan_inputs(frames["gray"], "gray", plan, np.array([2, 3])).numpy()
    for b, row in enumerate((2, 3)):
        x0, y0 = int(plan.x0[row]), int(plan.y0[row])
        crop = frames["gray"][1][:, y0:y0 + 198, x0:x0 + 198].astype(np.float64) / 255
        want = crop[..., ::-1] if row == 3 else crop
        np.testing.assert_allclose(x[b], want, rtol=0, atol=1e-7)
    # depth: millimetres clipped at 4 m (the default depth_max_mm) and scaled to [0, 1]
    d = plan_inputs(frames["depth"], "depth", plan, np.array([0])).numpy()[0]
    x0, y0 = int(plan.x0[0]), int(plan.y0[0])
    np.testing.assert_allclose(d, np.minimum(frames["depth"][0][:, y0:y0 + 198, x0:x0 + 198], 4000) / 4000,
                               rtol=0, atol=1e-7)
    # without the mirror: the same two random crops per step, neither mirrored
    plain = training_plan(resolve("paper", overrides=["augment.mirror=false"]), n, np.random.default_rng(5))
    assert not plain.mirror.any() and plain.x0.tolist() == plan.x0.tolist()
    # without augmentation: one row per step, the centre crop the agent acts on and the probe tests on
    centre = training_plan(resolve("paper", overrides=["augment.enabled=false"]), n, np.random.default_rng(5))
    assert centre.step.tolist() == [0, 1, 2]
    cropped = frames["depth"][:, :, 21:21 + 198, 61:61 + 198]
    np.testing.assert_array_equal(plan_inputs(frames["depth"], "depth", centre, np.arange(n)).numpy(),
                                  inputs(cropped, "depth", np.arange(n)).numpy())


def test_crops_are_refused_as_training_steps():
    from mdarqn_cli.evaluation.dqn_probe import dqn_probe

    crops = ProbeData(frames={"depth": np.zeros((4, 8, 198, 198), np.uint16)}, best=np.zeros(4, np.int64),
                      acceptable=[[0]] * 4, action=np.zeros(4, np.int64), success=np.zeros(4, bool))
    with pytest.raises(ValueError, match="whole frames"):
        dqn_probe(resolve("paper"), data=(crops, crops), updates=1, every=1)


@pytest.mark.parametrize("init", [0, 1])
def test_initialisation_k_is_the_day_one_network_of_campaign_seed_k(init):
    import torch

    from mdarqn_cli.agent.networks import make_stream
    from mdarqn_cli.protocol.stages.common import build_agent

    agent = build_agent(resolve("paper", overrides=[f"seed={init}"]))
    for stream in ("gray", "depth"):
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(init_seeds(0, 0, init, stream)[0])
            net = make_stream("mdarqn")
        campaign = agent.learners[stream].online.state_dict()
        for k, v in net.state_dict().items():
            assert torch.equal(v, campaign[k]), (stream, k)


def test_mean_over_initialisations_by_hand():
    a = [{"updates": 10, "handshake_auc": 0.5, "accuracy": 0.25, "tpr": 0.0, "fpr": None, "greedy_actions": [1]},
         {"updates": 20, "handshake_auc": 0.75, "accuracy": 0.5, "tpr": 0.5, "fpr": 0.0, "greedy_actions": [1]}]
    b = [{"updates": 10, "handshake_auc": 0.75, "accuracy": 0.5, "tpr": 1.0, "fpr": 0.5, "greedy_actions": [1]},
         {"updates": 20, "handshake_auc": 0.875, "accuracy": 0.75, "tpr": 0.0, "fpr": 0.25, "greedy_actions": [1]}]
    m = mean_curve([a, b])
    assert [p["updates"] for p in m] == [10, 20]
    assert m[0]["handshake_auc"] == 0.625 and m[0]["handshake_auc_range"] == [0.5, 0.75]
    assert m[0]["fpr"] is None and m[0]["fpr_range"] is None  # one initialisation had no negatives scored
    assert m[1] | {"per_init": None} == {"updates": 20, "handshake_auc": 0.8125, "handshake_auc_range": [0.75, 0.875],
                                          "accuracy": 0.625, "accuracy_range": [0.5, 0.75], "tpr": 0.25,
                                          "tpr_range": [0.0, 0.5], "fpr": 0.125, "fpr_range": [0.0, 0.25],
                                          "per_init": None}
    assert m[1]["per_init"] == [a[1], b[1]]


def mdarqn(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mdarqn_cli", *args], capture_output=True, text=True)


@pytest.mark.parametrize("args, words", [(["--stream", "sonar"], "--stream"), (["--updates", "0"], "need"),
                                         (["--inits", "0"], "--inits"),
                                         (["-c", "paper", "-c", "no-such-config"], "no-such-config")])
def test_bad_input_is_one_line_and_exit_2(args, words):
    p = mdarqn("env", "dqn-probe", *args)
    assert p.returncode == 2, p.stderr
    lines = [x for x in p.stderr.strip().splitlines() if x]
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in p.stderr


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("MDARQN_SLOW") != "1", reason="renders and trains (about 30 s): MDARQN_SLOW=1")
def test_a_small_run_compares_two_learners_on_the_same_steps():
    p = mdarqn("env", "dqn-probe", "-c", "paper", "-c", "paper-sim", "--steps", "50", "--test-steps", "25",
               "--updates", "2", "--every", "1", "--inits", "2", "--json")
    assert p.returncode == 0, p.stderr
    reports = json.loads(p.stdout)
    assert [r["config"] for r in reports] == ["paper", "paper-sim"]
    assert [r["optimizer"] for r in reports] == ["rmsprop", "adam"]
    assert [r["failure_penalty"] for r in reports] == [0.1, 1.0]
    for r in reports:
        assert [c["updates"] for c in r["curve"]] == [1, 2]
        assert r["train_steps"] == 50 and r["test_steps"] == 25 and r["inits"] == 2 and r["mirror"] is True
        for c in r["curve"]:
            per = c["per_init"]
            assert len(per) == 2 and all(sum(p["greedy_actions"]) == 25 for p in per)
            aucs = [p["handshake_auc"] for p in per]
            assert c["handshake_auc"] == pytest.approx(sum(aucs) / 2) and c["handshake_auc_range"] == sorted(aucs)
        # two initialisations are two networks: their scores differ somewhere (AUC over 25 steps)
        assert len({p["handshake_auc"] for c in r["curve"] for p in c["per_init"]}) > 1
    # the same gathered steps: the same successes and the same best constant for both
    assert reports[0]["train_handshake_successes"] == reports[1]["train_handshake_successes"]
    assert reports[0]["best_constant_accuracy"] == reports[1]["best_constant_accuracy"]
