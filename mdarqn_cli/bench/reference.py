"""The straightforward reference learner the benchmark compares against (issue 6).

Plain fp32, NCHW, the conv trunk run once per time step inside a Python loop over the 8 frames, and the
DQN update as first written (paper V-D, DESIGN.md section 4): online forward, a separate target forward,
Huber-1 loss summed over batch and steps, gradients clamped to [-5, 5], centred RMSProp. It shares the
weights' layout with `agent.networks` so that both learners do the same arithmetic, only organised
differently; the benchmark checks that they agree.
"""

from __future__ import annotations

import copy

import torch
import torch.nn.functional as F
from torch import nn

from mdarqn_cli.agent.learner import DQNRMSprop
from mdarqn_cli.agent.networks import HIDDEN, MDARQNStream, MDQNStream, dueling_q
from mdarqn_cli.constants import CROP


def reference_q(net: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """Q-values [B, T, 4] of `net` (an MDARQN or MDQN stream) on x [B, 8, 198, 198], step by step."""
    if isinstance(net, MDQNStream):
        return net.head(net.features(x.contiguous()).flatten(1)).unsqueeze(1)
    assert isinstance(net, MDARQNStream)
    b, t = x.shape[:2]
    h = x.new_zeros(b, HIDDEN)
    c = x.new_zeros(b, HIDDEN)
    qs = []
    for step in range(t):
        a = net.trunk(x[:, step].reshape(b, 1, CROP, CROP).contiguous()).flatten(2).transpose(1, 2)
        if net.attention is not None:
            att = net.attention
            alpha = att.w(torch.tanh(att.W_a(a) + att.W_h(h).unsqueeze(1))).squeeze(-1)
            beta = torch.softmax(alpha, dim=-1)
            z = (beta.unsqueeze(-1) * a).sum(dim=1)
        else:
            z = a.mean(dim=1)
        i, f, o, g = net.lstm.gates(torch.cat([z, h], dim=-1)).chunk(4, dim=-1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        qs.append(dueling_q(net, torch.relu(h) if net.q_head_relu else h))
    return torch.stack(qs, dim=1)


class ReferenceLearner:
    """One stream's DQN learner, written plainly: NCHW fp32 copies of `network` (online and target)."""

    def __init__(self, network: nn.Module, lr: float = 2.5e-4, gamma: float = 0.99, grad_clip: float = 5.0):
        self.online = copy.deepcopy(network).to(memory_format=torch.contiguous_format).float()
        self.target = copy.deepcopy(self.online).requires_grad_(False)
        self.gamma, self.grad_clip = gamma, grad_clip
        self.optimizer = DQNRMSprop(self.online.parameters(), lr=lr)

    def update(self, batch: dict[str, torch.Tensor]) -> float:
        """One minibatch update (all 8 steps in the loss); returns the summed Huber loss."""
        q = reference_q(self.online, batch["s"])
        q_sa = q.gather(-1, batch["a"].view(-1, 1, 1).expand(-1, q.shape[1], 1)).squeeze(-1)
        with torch.no_grad():
            y = batch["r"].unsqueeze(1) + self.gamma * reference_q(self.target, batch["s_next"]).max(-1).values
        loss = F.huber_loss(q_sa, y, reduction="sum", delta=1.0)
        self.optimizer.zero_grad()
        loss.backward()
        for p in self.online.parameters():
            p.grad.clamp_(-self.grad_clip, self.grad_clip)
        self.optimizer.step()
        return float(loss.detach())


__all__ = ["ReferenceLearner", "reference_q"]
