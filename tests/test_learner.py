"""DQN learner (DESIGN.md section 4): centred RMSProp by hand, Huber/TD clipping, gradient clamping,
TD targets from the target network, and a bit-identical state round trip."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file
from torch import nn

from mdarqn_cli.agent.agent import DualStreamAgent
from mdarqn_cli.agent.learner import DQNAdam, DQNRMSprop, StreamLearner
from mdarqn_cli.agent.networks import MDARQNStream, MDQNStream, StreamOutput

LR = 2.5e-4


class BiasQ(nn.Module):
    """A network whose Q_t(s, a) is a free parameter b[t, a] for every state: gradients are hand-computable."""

    def __init__(self, b: list[list[float]]) -> None:
        super().__init__()
        self.b = nn.Parameter(torch.tensor(b, dtype=torch.float32))

    def forward(self, x: torch.Tensor) -> StreamOutput:
        return StreamOutput(q=self.b.unsqueeze(0).expand(x.shape[0], -1, -1), attention=None)


def batch(a: list[int], r: list[float]) -> dict[str, torch.Tensor]:
    n = len(a)
    return {"s": torch.zeros(n, 1), "s_next": torch.zeros(n, 1), "a": torch.tensor(a, dtype=torch.int64),
            "r": torch.tensor(r, dtype=torch.float32)}


def rmsprop_first_step(w: float, dw: float, lr: float = LR) -> float:
    # g = 0.05 dw, g2 = 0.05 dw^2: w - lr dw / sqrt(0.05 dw^2 - 0.0025 dw^2 + 0.01).
    return w - lr * dw / math.sqrt(0.0475 * dw * dw + 0.01)


def test_one_dqn_rmsprop_step_by_hand():
    w = nn.Parameter(torch.tensor([1.0, -2.0]))
    opt = DQNRMSprop([w])
    (torch.tensor([2.0, 0.5]) * w).sum().backward()  # dw = [2, 0.5]
    opt.step()
    # dw = 2: sqrt(0.19 + 0.01) = 0.4472136; 1 - 2.5e-4 * 2 / 0.4472136 = 0.99888197.
    # dw = 0.5: sqrt(0.011875 + 0.01) = 0.1479020; -2 - 2.5e-4 * 0.5 / 0.1479020 = -2.00084515.
    torch.testing.assert_close(w.detach(), torch.tensor([0.99888197, -2.00084515]), rtol=0, atol=1e-7)
    # Second step, same gradient 2: g = 0.195, g2 = 0.39, sqrt(0.39 - 0.038025 + 0.01) = 0.6016436.
    opt.step()
    assert float(w.detach()[0]) == pytest.approx(0.99888197 - 2.5e-4 * 2 / 0.6016436, abs=1e-7)


def test_eps_is_inside_the_square_root():
    # torch's centred RMSprop puts eps outside the root: after one step it moves w by a different amount.
    w1, w2 = nn.Parameter(torch.tensor([1.0])), nn.Parameter(torch.tensor([1.0]))
    ours = DQNRMSprop([w1])
    theirs = torch.optim.RMSprop([w2], lr=LR, alpha=0.95, eps=0.01, centered=True)
    for w in (w1, w2):
        (2.0 * w).sum().backward()
    ours.step()
    theirs.step()
    assert float(w1.detach()) == pytest.approx(1 - LR * 2 / math.sqrt(0.2), abs=1e-7)
    assert float(w2.detach()) == pytest.approx(1 - LR * 2 / (math.sqrt(0.19) + 0.01), abs=1e-7)


def test_huber_clipping_and_gradient_clamping_by_hand():
    # Two time steps, gamma 0: y = r. Action 0: b = 3, r = 0 in 8 samples -> delta 3 clipped to 1 each,
    # gradient 8 on b[t, 0], clamped to 5. Action 1: b = 0.25, r = 0 in 2 samples -> gradient 0.5.
    b0 = [[3.0, 0.25, 0.0, 0.0], [3.0, 0.25, 0.0, 0.0]]
    learner = StreamLearner(BiasQ(b0), lr=LR, gamma=0.0)
    m = learner.update(batch([0] * 8 + [1] * 2, [0.0] * 10))
    # Huber: |3| -> 3 - 0.5 = 2.5 (x 8 x 2 steps); 0.25 -> 0.25^2 / 2 = 0.03125 (x 2 x 2).
    assert m["td_loss"] == pytest.approx(2.5 * 16 + 0.03125 * 4)
    assert m["clipped_fraction"] == pytest.approx(16 / 20)
    assert m["grad_clamped_fraction"] == pytest.approx(2 / 8)
    assert m["mean_max_q"] == pytest.approx(3.0)
    b = learner.online.b.detach()
    for t in range(2):
        assert float(b[t, 0]) == pytest.approx(rmsprop_first_step(3.0, 5.0), abs=1e-7)
        assert float(b[t, 1]) == pytest.approx(rmsprop_first_step(0.25, 0.5), abs=1e-7)
        assert float(b[t, 2]) == 0.0 and float(b[t, 3]) == 0.0


def test_loss_on_the_last_step_only():
    learner = StreamLearner(BiasQ([[1.0, 0, 0, 0]] * 3), lr=LR, gamma=0.0, loss_steps="last")
    m = learner.update(batch([0], [0.5]))
    assert m["td_loss"] == pytest.approx(0.5 * 0.5**2)  # one term, delta 0.5
    b = learner.online.b.detach()
    assert torch.equal(b[:2], torch.tensor([[1.0, 0, 0, 0]] * 2))
    assert float(b[2, 0]) == pytest.approx(rmsprop_first_step(1.0, 0.5), abs=1e-7)


def test_td_target_uses_the_target_network_until_synced():
    # y_t = r + 0.99 * max_a Q_target,t = 0.1 + 0.99 * 0.5 = 0.595; Q(s, 2) = 0.2: delta = -0.395.
    b0 = [[0.0, 0.5, 0.2, 0.1]]
    learner = StreamLearner(BiasQ(b0), lr=LR, gamma=0.99)
    m = learner.update(batch([2, 2], [0.1, 0.1]))
    assert m["td_loss"] == pytest.approx(2 * 0.5 * 0.395**2, rel=1e-5)
    assert torch.equal(learner.target.b.detach(), torch.tensor(b0))  # the target is not trained
    assert float(learner.online.b.detach()[0, 2]) == pytest.approx(rmsprop_first_step(0.2, -0.79), abs=1e-7)
    learner.sync_target()
    assert torch.equal(learner.target.b, learner.online.b)
    assert not learner.target.b.requires_grad


def test_bad_settings_are_refused():
    with pytest.raises(ValueError):
        StreamLearner(BiasQ([[0.0] * 4]), loss_steps="first")
    with pytest.raises(ValueError):
        StreamLearner(BiasQ([[0.0] * 4]), precision="fp16")
    with pytest.raises(ValueError):
        DQNRMSprop([nn.Parameter(torch.zeros(1))], lr=-1)


def real_batch(seed: int, n: int = 2) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {"s": torch.rand(n, 8, 198, 198, generator=g), "s_next": torch.rand(n, 8, 198, 198, generator=g),
            "a": torch.randint(0, 4, (n,), generator=g), "r": torch.tensor([1.0, -0.1][:n])}


def params(learner: StreamLearner) -> list[torch.Tensor]:
    return [p.detach().clone() for p in learner.online.parameters()]


@pytest.mark.parametrize("make", [MDARQNStream, MDQNStream])
def test_state_round_trip_continues_bit_identically(make, tmp_path):
    torch.manual_seed(0)
    a = StreamLearner(make())
    for i in range(2):
        a.update(real_batch(i))
    a.sync_target()
    a.update(real_batch(2))
    save_file(a.state(), tmp_path / "state.safetensors")
    snapshot = a.state()
    torch.manual_seed(1)  # differently initialised: everything must come from the saved state
    b = StreamLearner(make())
    b.load_state(load_file(tmp_path / "state.safetensors"))
    assert b.updates == 3
    torch.manual_seed(2)
    c = StreamLearner(make())
    c.load_state(snapshot)
    ma = a.update(real_batch(3))
    for other in (b, c):
        assert other.update(real_batch(3)) == ma
        for pa, po in zip(params(a), params(other), strict=True):
            assert torch.equal(pa, po)


def test_state_with_wrong_keys_is_refused():
    learner = StreamLearner(MDQNStream())
    flat = learner.state()
    del flat["online.head.0.weight"]
    with pytest.raises(ValueError, match="missing"):
        StreamLearner(MDQNStream()).load_state(flat)


# --- the dual-stream agent -------------------------------------------------------------------------------

def observation(rng: np.random.Generator, n: int | None = None) -> dict[str, np.ndarray]:
    shape = (8, 240, 320) if n is None else (n, 8, 240, 320)
    return {"gray": rng.integers(0, 256, size=shape, dtype=np.uint8),
            "depth": rng.integers(0, 6000, size=shape, dtype=np.uint16)}


def agent_batches(seed: int, n: int = 2) -> dict[str, dict[str, torch.Tensor]]:
    b = real_batch(seed, n)
    return {"gray": b, "depth": {**b, "s": b["s"].flip(-1), "s_next": b["s_next"].flip(-1)}}


def test_agent_act_fuses_the_streams_step_8_values():
    agent = DualStreamAgent(seed=3)
    rng = np.random.default_rng(0)
    d = agent.act(observation(rng), epsilon=0.0, rng=rng)
    assert d.greedy and set(d.q) == {"gray", "depth"}
    assert all(d.q[s].shape == (4,) and d.attention[s].shape == (8, 7, 7) for s in d.q)
    assert np.allclose(d.attention["gray"].sum(axis=(1, 2)), 1.0, atol=1e-5)

    def normalised(q: np.ndarray) -> np.ndarray:  # the guarded sum rule, written out again
        q = q.astype(np.float64)
        if q.min() <= 0:
            q = q - q.min() + 1e-6
        return q / q.sum()

    want = 0.5 * (normalised(d.q["gray"]) + normalised(d.q["depth"]))
    assert np.allclose(d.q_fused, want, atol=1e-6)
    assert d.action == int(np.argmax(d.q_fused))
    explore = agent.act(observation(rng), epsilon=1.0, rng=rng)
    assert not explore.greedy and 0 <= explore.action < 4
    with pytest.raises(ValueError, match="uint16"):
        agent.act({"gray": observation(rng)["gray"], "depth": np.zeros((8, 240, 320), np.float32)}, 0.0, rng)
    with pytest.raises(ValueError, match="'depth'"):
        agent.act({"gray": observation(rng)["gray"]}, 0.0, rng)


def test_agent_batch_evaluation_matches_single_decisions():
    agent = DualStreamAgent(model="mdqn", seed=4)
    rng = np.random.default_rng(1)
    obs = observation(rng, 3)
    fused, q, att = agent.q_values(obs, batch_size=2)
    assert fused.shape == (3, 4) and q["depth"].shape == (3, 4) and att["gray"] is None
    one = agent.act({k: v[1] for k, v in obs.items()}, epsilon=0.0, rng=rng)
    assert np.allclose(one.q_fused, fused[1], atol=1e-5)


def test_agent_seed_decides_the_initial_weights():
    a, b = DualStreamAgent(model="mdqn", seed=5), DualStreamAgent(model="mdqn", seed=5)
    c = DualStreamAgent(model="mdqn", seed=6)
    gray_only = DualStreamAgent(model="mdqn", seed=5, streams=("gray",))
    pa, pc = params(a.learners["gray"]), params(c.learners["gray"])
    assert all(torch.equal(x, y) for x, y in zip(pa, params(b.learners["gray"]), strict=True))
    assert all(torch.equal(x, y) for x, y in zip(pa, params(gray_only.learners["gray"]), strict=True))
    assert not torch.equal(pa[0], pc[0])
    assert not torch.equal(pa[0], params(a.learners["depth"])[0])


def test_agent_state_resumes_bit_identically(tmp_path):
    a = DualStreamAgent(model="mdqn", seed=1)
    a.update(agent_batches(0))
    a.sync_target()
    a.update(agent_batches(1))
    save_file(a.state(), tmp_path / "agent.safetensors")
    b = DualStreamAgent(model="mdqn", seed=2)
    b.load_state(load_file(tmp_path / "agent.safetensors"))
    ma, mb = a.update(agent_batches(2)), b.update(agent_batches(2))
    assert ma == mb
    fa, fb = a.state(), b.state()
    assert fa.keys() == fb.keys() and all(torch.equal(fa[k], fb[k]) for k in fa)
    with pytest.raises(ValueError, match="streams"):
        DualStreamAgent(model="mdqn", streams=("depth",)).load_state(fa)


def test_agent_state_file_is_the_one_format_the_stages_share(tmp_path):
    """state() through the stages' writer and reader into a fresh, differently seeded agent: bit-exact, the
    next update identical, the file's bytes a function of the state alone, and state() a snapshot."""
    from mdarqn_cli.protocol.atomic import read_tensors, write_tensors

    a = DualStreamAgent(seed=1)
    a.update(agent_batches(0))
    a.sync_target()
    a.update(agent_batches(1))
    snapshot = a.state()
    write_tensors(tmp_path / "state.safetensors", snapshot)
    write_tensors(tmp_path / "again.safetensors", dict(reversed(list(a.state().items()))))
    assert (tmp_path / "state.safetensors").read_bytes() == (tmp_path / "again.safetensors").read_bytes()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    b = DualStreamAgent(seed=2)
    b.load_state(read_tensors(tmp_path / "state.safetensors"))
    assert all(torch.equal(x, y) for s in ("gray", "depth") for x, y in
               zip(params(a.learners[s]), params(b.learners[s]), strict=True))
    assert b.learners["gray"].updates == 2
    assert a.update(agent_batches(2)) == b.update(agent_batches(2))
    sa, sb = a.state(), b.state()
    assert sa.keys() == sb.keys() == snapshot.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)
    key = "gray.online.trunk.0.weight"
    assert not torch.equal(sa[key], snapshot[key])  # the update moved the weights, not the snapshot's copy
    assert torch.equal(snapshot[key], read_tensors(tmp_path / "state.safetensors")[key])


def test_agent_weights_files(tmp_path):
    a = DualStreamAgent(seed=1)
    paths = a.save_weights(tmp_path / "online")
    assert [p.name for p in paths] == ["online_gray.safetensors", "online_depth.safetensors"]
    b = DualStreamAgent(seed=2)
    b.load_weights(tmp_path / "online")
    for s in ("gray", "depth"):
        assert all(torch.equal(x, y) for x, y in zip(params(a.learners[s]), params(b.learners[s]), strict=True))
    with pytest.raises(ValueError, match="model"):
        DualStreamAgent(model="mdqn").load_weights(tmp_path / "online")
    with pytest.raises(ValueError, match="no such"):
        b.load_weights(tmp_path / "missing")
    (tmp_path / "bad_gray.safetensors").write_bytes(b"not a safetensors file")
    (tmp_path / "bad_depth.safetensors").write_bytes(b"x")
    with pytest.raises(ValueError, match="readable"):
        b.load_weights(tmp_path / "bad")


def test_agent_bf16_runs_with_fp32_master_weights():
    agent = DualStreamAgent(seed=0, precision="bf16", streams=("depth",))
    m = agent.update({"depth": real_batch(0)})["depth"]
    assert np.isfinite(m["td_loss"])
    assert all(p.dtype == torch.float32 for p in agent.learners["depth"].online.parameters())
    d = agent.act(observation(np.random.default_rng(0)), 0.0, np.random.default_rng(0))
    assert d.q_fused.dtype == np.float32 and np.isfinite(d.q_fused).all()


def test_campaign_config_reaches_the_optimizer_and_the_clamp():
    """learn.rms_decay, learn.rms_eps and learn.grad_clip each change the update they name (hand values on
    the BiasQ network: gamma 0, one sample of action 0 with Q = 3 and r = 0, so dw = 1 per time step)."""
    from mdarqn_cli.config import resolve
    from mdarqn_cli.protocol.stages.common import build_agent

    cfg = resolve(None, overrides=["learn.rms_decay=0.9", "learn.rms_eps=0.0001", "learn.grad_clip=0.5",
                                   "precision=fp32"])
    agent = build_agent(cfg)
    for learner in agent.learners.values():
        group = learner.optimizer.param_groups[0]
        assert (group["decay"], group["eps"], learner.grad_clip) == (0.9, 0.0001, 0.5)

    def first_step(decay: float, eps: float, clip: float) -> float:
        learner = StreamLearner(BiasQ([[3.0, 0, 0, 0]]), lr=LR, gamma=0.0, rms_decay=decay, rms_eps=eps,
                                grad_clip=clip)
        learner.update(batch([0], [0.0]))  # delta 3 clipped: dw = 1
        return float(learner.online.b.detach()[0, 0])

    def by_hand(decay: float, eps: float, dw: float) -> float:
        g, g2 = (1 - decay) * dw, (1 - decay) * dw * dw
        return 3.0 - LR * dw / math.sqrt(g2 - g * g + eps)

    assert first_step(0.95, 0.01, 5.0) == pytest.approx(by_hand(0.95, 0.01, 1.0), abs=1e-7)
    assert first_step(0.9, 0.01, 5.0) == pytest.approx(by_hand(0.9, 0.01, 1.0), abs=1e-7)
    assert first_step(0.95, 1e-4, 5.0) == pytest.approx(by_hand(0.95, 1e-4, 1.0), abs=1e-7)
    assert first_step(0.95, 0.01, 0.5) == pytest.approx(by_hand(0.95, 0.01, 0.5), abs=1e-7)
    assert len({first_step(0.95, 0.01, 5.0), first_step(0.9, 0.01, 5.0), first_step(0.95, 1e-4, 5.0),
                first_step(0.95, 0.01, 0.5)}) == 4


def test_dqn_adam_matches_torch_adam_and_the_first_step_by_hand():
    """`optimizer: adam` (issue 11's deviation): torch's own Adam is the independent reference; its first step
    moves every weight by lr against the gradient's sign (g / sqrt(g2) = sign(dw) after bias correction)."""
    torch.manual_seed(0)
    w1 = nn.Parameter(torch.randn(5))
    w2 = nn.Parameter(w1.detach().clone())
    ours, theirs = DQNAdam([w1], lr=1e-3), torch.optim.Adam([w2], lr=1e-3)
    start = w1.detach().clone()
    for t in range(1, 6):
        for w, opt in ((w1, ours), (w2, theirs)):
            opt.zero_grad()
            ((w - 0.3 * t) ** 2 * torch.arange(1.0, 6.0)).sum().backward()
        if t == 1:
            dw = w1.grad.detach().clone()
        ours.param_groups[0]["t"] = t
        ours.step()
        theirs.step()
        if t == 1:
            torch.testing.assert_close(w1.detach(), start - 1e-3 * dw.sign(), rtol=0, atol=1e-7)
        torch.testing.assert_close(w1.detach(), w2.detach(), rtol=1e-6, atol=1e-7)


def test_adam_learner_resumes_bit_identically_and_differs_from_rmsprop():
    """The learner sets Adam's t from its own update counter, which its state() carries: a learner loaded from
    the state of one that made 2 updates makes the same third update; RMSProp's differs."""
    def learner(opt: str) -> StreamLearner:
        torch.manual_seed(0)
        return StreamLearner(MDQNStream(), gamma=0.0, optimizer=opt)

    a = learner("adam")
    for i in range(2):
        a.update(real_batch(i))
    b = learner("adam")
    b.load_state(a.state())
    assert b.optimizer.param_groups[0]["t"] == 1 and b.updates == 2  # t comes from updates, not the group
    a.update(real_batch(2))
    b.update(real_batch(2))
    assert all(torch.equal(x, y) for x, y in zip(params(a), params(b), strict=True))
    assert a.optimizer.param_groups[0]["t"] == 3
    c = learner("rmsprop")
    for i in range(3):
        c.update(real_batch(i))
    assert not all(torch.equal(x, y) for x, y in zip(params(a), params(c), strict=True))


def test_campaign_config_chooses_the_optimizer():
    from mdarqn_cli.config import resolve
    from mdarqn_cli.protocol.stages.common import build_agent

    assert all(isinstance(lr.optimizer, DQNRMSprop) for lr in build_agent(resolve(None)).learners.values())
    agent = build_agent(resolve(None, overrides=["learn.optimizer=adam", "precision=fp32"]))
    assert all(isinstance(lr.optimizer, DQNAdam) for lr in agent.learners.values())
    with pytest.raises(ValueError, match="optimizer"):
        StreamLearner(MDQNStream(), optimizer="sgd")


def test_learning_signs_by_hand():
    from mdarqn_cli.agent.learner import learning_signs, update_ratios

    q = torch.tensor([[1.0, 2.0, 3.0, 4.0], [3.0, 2.0, 1.0, 0.0]])
    s = learning_signs(q, torch.full((2, 8, 7, 7), 1 / 49))
    # across states: per action std of (1, 3), (2, 2), (3, 1), (4, 0) = 1, 0, 1, 2 -> mean 1.0
    assert s["q_state_spread"] == pytest.approx(1.0)
    # across actions: std of 1..4 = sqrt(1.25) in both rows
    assert s["q_action_spread"] == pytest.approx(math.sqrt(1.25))
    assert s["attention_entropy"] == pytest.approx(math.log(49), abs=1e-5)
    r = update_ratios({"trunk.0.weight": torch.tensor([3.0, 4.0]), "trunk.0.bias": torch.tensor([0.0])},
                      {"trunk.0.weight": torch.tensor([3.0, 4.5]), "trunk.0.bias": torch.tensor([0.0])})
    assert r == {"trunk.0": pytest.approx(0.5 / 5.0)}


def test_gate_saturation_and_feature_scale_by_hand():
    """Issue 11's saturation sign on a real MDARQN stream with weights set by hand.

    Trunk weights 0 and last bias 0.5: every a_l = relu(0.5) = 0.5, so z_t = sum beta_l a_l = 0.5 whatever
    beta (feature_scale 0.5). LSTM weights 0: the pre-activations are the biases, here 10 on the first half
    of the 4H gates and 1 on the rest, so half of them lie beyond +-4 at every step (saturation 0.5)."""
    from mdarqn_cli.agent.learner import learning_signs
    from mdarqn_cli.agent.networks import HIDDEN, MDARQNStream

    net = MDARQNStream()
    with torch.no_grad():
        for layer in net.trunk:
            if isinstance(layer, torch.nn.Conv2d):
                layer.weight.zero_()
                layer.bias.zero_()
        net.trunk[-2].bias.fill_(0.5)
        net.lstm.gates.weight.zero_()
        net.lstm.gates.bias[: 2 * HIDDEN] = 10.0
        net.lstm.gates.bias[2 * HIDDEN:] = 1.0
        out = net(torch.rand(3, 8, 198, 198))
    assert float(out.feature_scale) == pytest.approx(0.5)
    assert float(out.gate_saturation) == pytest.approx(0.5)
    s = learning_signs(out.q[:, -1], out.attention, out.gate_saturation, out.feature_scale)
    assert s["lstm_saturation"] == pytest.approx(0.5) and s["feature_scale"] == pytest.approx(0.5)
    with torch.no_grad():
        net.lstm.gates.bias.fill_(-3.9)  # inside +-4: nothing saturated
        assert float(net(torch.rand(2, 8, 198, 198)).gate_saturation) == 0.0


def test_gesture_cost_charges_looks_and_waves_by_hand():
    """`learn.gesture_cost` c (a named deviation): eq. 1's r is the paper's reward less c for a look or a wave.
    BiasQ at Q = 0 everywhere over 2 time steps, gamma 0, one sample of each action with the world's rewards
    0, 0, 0, 1 and c = 0.25: y = 0, -0.25, -0.25, 1, so the deltas are 0, 0.25, 0.25, -1 and the summed Huber
    loss is 2 x (0 + 0.03125 + 0.03125 + 0.5) = 1.125, against 2 x 0.5 = 1.0 for the paper's reward; the
    gradient on b[t, look] is 0.25 per step (clamped at 5, untouched)."""
    from mdarqn_cli.agent.learner import learning_reward
    from mdarqn_cli.config import ConfigError, resolve
    from mdarqn_cli.protocol.stages.common import build_agent
    from mdarqn_cli.protocol.stages.learn import config_slice

    r = torch.tensor([0.0, 0.0, 0.0, -1.0, 1.0])
    a = torch.tensor([0, 1, 2, 3, 3])
    torch.testing.assert_close(learning_reward(r, a, 0.25), torch.tensor([0.0, -0.25, -0.25, -1.0, 1.0]))
    assert learning_reward(r, a, 0.0) is r
    zeros = [[0.0] * 4, [0.0] * 4]
    charged = StreamLearner(BiasQ(zeros), lr=LR, gamma=0.0, gesture_cost=0.25)
    paper = StreamLearner(BiasQ(zeros), lr=LR, gamma=0.0)
    assert charged.update(batch([0, 1, 2, 3], [0.0, 0.0, 0.0, 1.0]))["td_loss"] == pytest.approx(1.125)
    assert paper.update(batch([0, 1, 2, 3], [0.0, 0.0, 0.0, 1.0]))["td_loss"] == pytest.approx(1.0)
    # b[t, look] moved by one RMSProp step on dw = 0.25 (down: Q is above its target -0.25)
    assert float(charged.online.b.detach()[0, 1]) == pytest.approx(rmsprop_first_step(0.0, 0.25), abs=1e-7)
    assert float(paper.online.b.detach()[0, 1]) == 0.0
    # the campaign's key reaches both streams' learners, changes the learn stage's fingerprint only when set,
    # and is validated
    agent = build_agent(resolve(None, overrides=["learn.gesture_cost=0.03", "precision=fp32"]))
    assert {m: lr.gesture_cost for m, lr in agent.learners.items()} == {"gray": 0.03, "depth": 0.03}
    assert "gesture_cost" not in config_slice(resolve(None), 1)["learn"]  # campaigns before the key
    assert config_slice(resolve(None, overrides=["learn.gesture_cost=0.03"]), 1)["learn"]["gesture_cost"] == 0.03
    with pytest.raises(ConfigError, match="learn.gesture_cost"):
        resolve(None, overrides=["learn.gesture_cost=-0.1"])
