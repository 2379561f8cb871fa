"""MDARQN and MDQN streams against the architecture of DESIGN.md section 4, worked by hand."""

from __future__ import annotations

import pytest
import torch

from mdarqn_cli.agent.networks import MDARQNStream, MDQNStream, conv_trunk


def conv_out(n: int, k: int, s: int, p: int = 0) -> int:
    return (n + 2 * p - k) // s + 1


def n_params(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def test_trunk_shapes_198_64_29_12_7():
    # (198-9)/3+1 = 64; (64-8)/2+1 = 29; (29-7)/2+1 = 12; (12-6)/1+1 = 7.
    assert [conv_out(198, 9, 3), conv_out(64, 8, 2), conv_out(29, 7, 2), conv_out(12, 6, 1)] == [64, 29, 12, 7]
    trunk = conv_trunk()
    x = torch.zeros(2, 1, 198, 198)
    sizes = []
    for layer in trunk:
        x = layer(x)
        if isinstance(layer, torch.nn.Conv2d):
            sizes.append(tuple(x.shape[1:]))
    assert sizes == [(16, 64, 64), (32, 29, 29), (64, 12, 12), (256, 7, 7)]


def test_mdarqn_parameter_count_by_hand():
    trunk = (16 * 1 * 9 * 9 + 16) + (32 * 16 * 8 * 8 + 32) + (64 * 32 * 7 * 7 + 64) + (256 * 64 * 6 * 6 + 256)
    assert trunk == 1312 + 32800 + 100416 + 590080 == 724608
    attention = (256 * 256 + 256) + 256 * 256 + (256 + 1)  # W_a + b_a, W_h, w + b (eq. 6)
    lstm = 4 * 256 * (256 + 256) + 4 * 256  # one matrix on [z; h] and one bias per gate (eq. 3-5)
    head = 256 * 4 + 4
    assert n_params(MDARQNStream()) == trunk + attention + lstm + head == 1382533
    # FACTS.md: "about 1.38 M parameters per stream".
    assert n_params(MDARQNStream(attention=False)) == trunk + lstm + head == 1250948
    assert n_params(MDARQNStream(q_head_relu=False)) == 1382533


def test_mdqn_shapes_and_parameter_count_by_hand():
    # 198 -pad1, 9x9 s3-> 64 -pool-> 32 -5x5-> 28 -pool-> 14 -5x5-> 10 -pool-> 5: 64*5*5 = 1600.
    assert conv_out(198, 9, 3, 1) == 64 and conv_out(32, 5, 1) == 28 and conv_out(14, 5, 1) == 10
    expected = ((16 * 8 * 81 + 16) + (32 * 16 * 25 + 32) + (64 * 32 * 25 + 64)
                + (1600 * 256 + 256) + (256 * 4 + 4))
    assert expected == 485364
    net = MDQNStream()
    assert n_params(net) == expected
    assert tuple(net.features(torch.zeros(1, 8, 198, 198)).shape) == (1, 64, 5, 5)
    out = net(torch.rand(3, 8, 198, 198))
    assert tuple(out.q.shape) == (3, 1, 4) and out.attention is None


def test_mdarqn_outputs_and_attention_rows_sum_to_one():
    torch.manual_seed(0)
    out = MDARQNStream()(torch.rand(2, 8, 198, 198))
    assert tuple(out.q.shape) == (2, 8, 4)
    assert tuple(out.attention.shape) == (2, 8, 7, 7)
    assert torch.all(out.attention >= 0)
    torch.testing.assert_close(out.attention.sum(dim=(-1, -2)), torch.ones(2, 8))


def test_no_attention_is_uniform():
    out = MDARQNStream(attention=False)(torch.rand(1, 8, 198, 198))
    assert torch.equal(out.attention, torch.full((1, 8, 7, 7), 1 / 49))


def test_wrong_input_shape_is_refused():
    with pytest.raises(ValueError, match="198"):
        MDARQNStream()(torch.zeros(1, 8, 200, 200))
    with pytest.raises(ValueError, match="198"):
        MDQNStream()(torch.zeros(1, 4, 198, 198))


def test_gradients_reach_attention_and_none_without_it():
    torch.manual_seed(1)
    net = MDARQNStream()
    net(torch.rand(2, 8, 198, 198)).q.sum().backward()
    for name in ("W_a.weight", "W_a.bias", "W_h.weight", "w.weight"):
        grad = dict(net.attention.named_parameters())[name].grad
        assert grad is not None and float(grad.abs().sum()) > 0, name
    # The scalar b of eq. 6 shifts every alpha_l alike: softmax cancels it, its gradient is ~0.
    assert abs(float(net.attention.w.bias.grad)) < 1e-6
    bare = MDARQNStream(attention=False)
    bare(torch.rand(2, 8, 198, 198)).q.sum().backward()
    names = [n for n, _ in bare.named_parameters()]
    assert not any(n.startswith("attention") for n in names)
    assert all(p.grad is not None for p in bare.parameters())


def test_step_t_sees_only_frames_up_to_t():
    torch.manual_seed(2)
    net = MDARQNStream()
    x = torch.rand(1, 8, 198, 198)
    y = x.clone()
    y[:, 5:] = torch.rand(1, 3, 198, 198)
    qa, qb = net(x).q, net(y).q
    assert torch.equal(qa[:, :5], qb[:, :5])
    assert not torch.equal(qa[:, 5:], qb[:, 5:])


def test_states_in_a_batch_are_independent():
    # The LSTM state is zeroed for every sample: a sample's Q does not depend on its batch mates.
    torch.manual_seed(3)
    net = MDARQNStream()
    x = torch.rand(3, 8, 198, 198)
    torch.testing.assert_close(net(x).q[1:2], net(x[1:2]).q, rtol=1e-5, atol=1e-6)


def test_attention_follows_the_hidden_state():
    # Eq. 6 conditions alpha on h_{t-1}: with the same frame at every step, step 1 (h_0 = 0) and step 2
    # see identical features a_l and differ only through W_h h_1; with W_h zeroed their maps are identical.
    torch.manual_seed(4)
    net = MDARQNStream()
    x = torch.rand(1, 1, 198, 198).expand(1, 8, 198, 198).contiguous()
    with torch.no_grad():
        net.attention.W_h.weight.mul_(100)  # at initialisation its effect is below float resolution
        beta = net(x).attention
        assert float((beta[0, 0] - beta[0, 1]).abs().max()) > 1e-6
        net.attention.W_h.weight.zero_()
        beta = net(x).attention
    assert torch.equal(beta[0, 0], beta[0, 1])
