"""DQN learning of one stream (Mnih et al. 2015 as the authors ran it; paper V-D; DESIGN.md section 4).

Per minibatch of (s, a, r, s'):

    y_t   = r + gamma * max_a' Q_target,t(s', a')          (target network, same time step t, no grad)
            (r - gesture_cost for a look or a wave: the named deviation `learn.gesture_cost`, `learning_reward`)
    loss  = sum over batch and steps t of Huber_1(Q_t(s, a) - y_t)
    grads clamped element-wise to [-5, 5], then one centred RMSProp step (DQNRMSprop), or, as the named
    deviation `optimizer: adam` (issue 11; the authors' later SocialDQN used Adam 2.5e-4), one Adam step
    (DQNAdam).

With `learn.n_step` n > 1 (a named deviation, issue 11: Sutton & Barto ch. 7; Rainbow's n = 3) the batch carries
the experience's next n rewards and actions and y is an n-step return (`n_step_return`):

    y_t   = sum_{k<m} gamma^k r'_{i+k} + gamma^m * max_a' Q_target,t(s_{i+m}, a')   (m <= n: the day or episode ends)

with r' the learning reward of each step (`learning_reward`), so a look's target holds the handshake it led to a
few steps later, not only yesterday's value of the next frames.

Huber with delta 1 is exactly "TD error clipped to [-1, 1]": its gradient is clip(delta, -1, 1).
loss_steps="all" uses all 8 steps of MDARQN (authors' DARQN code), "last" step 8 only; MDQN has one.

No terminal flag: a campaign never samples an experience without a successor (the last step of a day
is not used as s), so every target bootstraps.

With `agent.weight_average` H > 0 (a named deviation, issue 11: Polyak & Juditsky 1992; for DQN, Nikishin et al.
2018, "Improving stability in deep reinforcement learning with weight averaging") the learner also keeps an
average of the online weights over its updates, and the robot acts with it (`StreamLearner.acting`):

    theta_avg <- theta_avg + alpha_k (theta_k - theta_avg),   alpha_k = max(1 / H, 1 / k)   after update k

(the mean of every update's weights while k <= H, then an exponential average of horizon H), while learning, its
targets and the target network stay the paper's: the online network's. With `agent.average_days` k > 0 (the same
deviation over days, SWA's averaging of the ends of its cycles, Izmailov et al. 2018) the robot acts instead with
the mean of the online weights at the end of the last k learn days (`close_day`).

`StreamLearner.state()` is one stream's part of the agent's one save format (`DualStreamAgent.state()`).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable

import torch
import torch.nn.functional as F
from torch import nn

from mdarqn_cli.constants import GESTURES

LOSS_STEPS: tuple[str, ...] = ("all", "last")
OPTIMIZERS: tuple[str, ...] = ("rmsprop", "adam")
PRECISIONS: tuple[str, ...] = ("fp32", "bf16")


def learning_reward(r: torch.Tensor, a: torch.Tensor, gesture_cost: float = 0.0) -> torch.Tensor:
    """The r of eq. 1 as the learner uses it: the paper's reward (V-C), less `gesture_cost` where a [B] is a
    look or a wave (`learn.gesture_cost`, a named deviation; 0, the paper's, returns r as it is)."""
    if not gesture_cost:
        return r
    gesture = (a.unsqueeze(-1) == torch.tensor(GESTURES, device=a.device)).any(-1)
    return r - float(gesture_cost) * gesture.to(r.dtype)


def n_step_return(r_seq: torch.Tensor, a_seq: torch.Tensor, n_steps: torch.Tensor, gamma: float,
                  gesture_cost: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
    """(G [B], gamma^m [B]) of an n-step return (`learn.n_step`): G = sum_{k<m} gamma^k r'_k over the first m =
    `n_steps` entries of the rewards `r_seq` [B, n] and actions `a_seq` [B, n], r' = `learning_reward` (the gesture
    cost charged per step), and the discount of the bootstrap term, so y = G + gamma^m max_a' Q_target(s_{i+m})."""
    r_seq = r_seq.float()
    k = torch.arange(r_seq.shape[1], device=r_seq.device)
    live = k.unsqueeze(0) < n_steps.to(r_seq.device).view(-1, 1)
    r = learning_reward(r_seq.flatten(), a_seq.to(r_seq.device).flatten(), gesture_cost).view_as(r_seq)
    powers = torch.tensor(float(gamma), dtype=torch.float64, device=r_seq.device) ** k.double()
    g = (r.double() * powers * live.double()).sum(-1)
    discount = torch.tensor(float(gamma), dtype=torch.float64, device=r_seq.device) ** n_steps.double().to(r_seq.device)
    return g.float(), discount.float()


class TwoBufferOptimizer(torch.optim.Optimizer):
    """The loop both optimisers share: per parameter with a gradient, two running buffers "g" and "g2"
    (zeros at the first step; the agent's save format holds them), then `move`."""

    @torch.no_grad()
    def step(self, closure: Callable[[], torch.Tensor] | None = None) -> torch.Tensor | None:
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        for group in self.param_groups:
            for p in group["params"]:
                if p.grad is None:
                    continue
                state = self.state[p]
                if not state:
                    state["g"] = torch.zeros_like(p)
                    state["g2"] = torch.zeros_like(p)
                self.move(p, p.grad, state["g"], state["g2"], group)
        return loss

    def move(self, p: torch.Tensor, dw: torch.Tensor, g: torch.Tensor, g2: torch.Tensor, group: dict) -> None:
        raise NotImplementedError


class DQNRMSprop(TwoBufferOptimizer):
    """DeepMind's centred RMSProp (dqn/NeuralQLearner.lua), eps inside the square root:

        g  = decay * g  + (1 - decay) * dw
        g2 = decay * g2 + (1 - decay) * dw^2
        w -= lr * dw / sqrt(g2 - g^2 + eps)

    with g, g2 starting at 0. (torch.optim.RMSprop(centered=True) adds eps outside the root.)
    """

    def __init__(self, params: Iterable[torch.Tensor], lr: float = 2.5e-4, decay: float = 0.95,
                 eps: float = 0.01) -> None:
        if lr <= 0 or not 0 <= decay < 1 or eps <= 0:
            raise ValueError(f"DQNRMSprop: bad hyper-parameters lr={lr} decay={decay} eps={eps}")
        super().__init__(params, dict(lr=lr, decay=decay, eps=eps))

    def move(self, p: torch.Tensor, dw: torch.Tensor, g: torch.Tensor, g2: torch.Tensor, group: dict) -> None:
        decay = group["decay"]
        g.mul_(decay).add_(dw, alpha=1 - decay)
        g2.mul_(decay).addcmul_(dw, dw, value=1 - decay)
        p.addcdiv_(dw, (g2 - g * g).add_(group["eps"]).sqrt_(), value=-group["lr"])


class DQNAdam(TwoBufferOptimizer):
    """Adam (Kingma & Ba 2015) in the same two buffers as `DQNRMSprop`, so one save format holds either:

        g  = b1 * g  + (1 - b1) * dw                   (first moment)
        g2 = b2 * g2 + (1 - b2) * dw^2                 (second moment)
        w -= lr * (g / (1 - b1^t)) / (sqrt(g2 / (1 - b2^t)) + eps)

    t is the update number, which the caller sets as `group["t"]` before each step (the learner's update
    counter, itself part of the saved state), so a resumed run continues bit-identically.
    """

    def __init__(self, params: Iterable[torch.Tensor], lr: float = 2.5e-4, betas: tuple[float, float] = (0.9, 0.999),
                 eps: float = 1e-8) -> None:
        if lr <= 0 or not all(0 <= b < 1 for b in betas) or eps <= 0:
            raise ValueError(f"DQNAdam: bad hyper-parameters lr={lr} betas={betas} eps={eps}")
        super().__init__(params, dict(lr=lr, betas=tuple(betas), eps=eps, t=1))

    def move(self, p: torch.Tensor, dw: torch.Tensor, g: torch.Tensor, g2: torch.Tensor, group: dict) -> None:
        (b1, b2), t = group["betas"], int(group["t"])
        g.mul_(b1).add_(dw, alpha=1 - b1)
        g2.mul_(b2).addcmul_(dw, dw, value=1 - b2)
        denom = (g2 / (1 - b2 ** t)).sqrt_().add_(group["eps"])
        p.addcdiv_(g, denom, value=-group["lr"] / (1 - b1 ** t))


def learning_signs(q: torch.Tensor, attention: torch.Tensor | None, gate_saturation: torch.Tensor | None = None,
                   feature_scale: torch.Tensor | None = None) -> dict[str, float]:
    """Is the network looking at its input yet? (issue 11) For step-8 Q [B, 4] of a minibatch:

    - q_state_spread: the standard deviation of Q across the batch's states, averaged over actions;
    - q_action_spread: the standard deviation across the 4 actions, averaged over states.

    An input-blind network has state spread ~ 0 while its action spread comes from the head's biases.
    attention_entropy: the mean entropy of beta (nats) over states and time steps, against ln 49 = 3.89
    for uniform attention (None without attention).

    lstm_saturation (MDARQN): the share of the LSTM's gate pre-activations beyond +-4 (`networks.SATURATED`),
    and feature_scale: the mean |z_t| fed to it. Trunk features that grow (from about 0.01 at initialisation
    to 1-15 over a few days under Adam, measured on campaigns) drive the gates into saturation, where h_t,
    and Q, can stop depending on the frames: read it beside the state spread.
    """
    out = {"q_state_spread": float(q.std(dim=0, unbiased=False).mean()) if q.shape[0] > 1 else 0.0,
           "q_action_spread": float(q.std(dim=1, unbiased=False).mean())}
    if attention is not None:
        beta = attention.float().flatten(2).clamp_min(1e-12)
        out["attention_entropy"] = float(-(beta * beta.log()).sum(-1).mean())
    if gate_saturation is not None:
        out["lstm_saturation"] = float(gate_saturation)
    if feature_scale is not None:
        out["feature_scale"] = float(feature_scale)
    return out


def update_ratios(before: dict[str, torch.Tensor], after: dict[str, torch.Tensor]) -> dict[str, float]:
    """||w_after - w_before|| / ||w_before|| per layer (parameters grouped by module: trunk.0, attention,
    lstm, q_head, ...): how far one update moves each layer (about 1e-3 is healthy; 1e-7 is a layer that
    does not learn)."""
    groups: dict[str, list[float]] = {}
    for name, w0 in before.items():
        layer = name.rsplit(".", 1)[0]
        if layer.startswith("attention."):
            layer = "attention"
        g = groups.setdefault(layer, [0.0, 0.0])
        g[0] += float((after[name].detach() - w0).pow(2).sum())
        g[1] += float(w0.pow(2).sum())
    return {k: (d / w) ** 0.5 if w > 0 else 0.0 for k, (d, w) in groups.items()}


class StreamLearner:
    """The online and target networks of one stream, their loss and optimizer (paper V-D).

    `network` becomes the online network; the target starts as its copy (`sync_target` repeats that,
    once per day in the campaign). precision="bf16" runs the forward passes under CPU/CUDA bf16 autocast
    with fp32 master weights, loss and optimizer.
    """

    def __init__(self, network: nn.Module, lr: float = 2.5e-4, gamma: float = 0.99, loss_steps: str = "all",
                 grad_clip: float = 5.0, precision: str = "fp32", device: str | torch.device = "cpu",
                 rms_decay: float = 0.95, rms_eps: float = 0.01, optimizer: str = "rmsprop",
                 gesture_cost: float = 0.0, average_updates: int = 0, average_days: int = 0) -> None:
        if loss_steps not in LOSS_STEPS:
            raise ValueError(f"loss_steps must be one of {LOSS_STEPS}, got {loss_steps!r}")
        if precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")
        if not 0 <= gamma <= 1:
            raise ValueError(f"gamma must be in [0, 1], got {gamma}")
        if optimizer not in OPTIMIZERS:
            raise ValueError(f"optimizer must be one of {OPTIMIZERS}, got {optimizer!r}")
        if int(average_updates) != average_updates or average_updates < 0:
            raise ValueError(f"average_updates must be an integer >= 0, got {average_updates!r}")
        if int(average_days) != average_days or average_days < 0:
            raise ValueError(f"average_days must be an integer >= 0, got {average_days!r}")
        if average_updates and average_days:
            raise ValueError("average_updates and average_days: choose one way of averaging the acting weights")
        self.device = torch.device(device)
        self.online = network.to(self.device)
        self.target = copy.deepcopy(self.online)
        self.target.requires_grad_(False)
        self.gamma = float(gamma)
        self.gesture_cost = float(gesture_cost)
        self.loss_steps = loss_steps
        self.grad_clip = float(grad_clip)
        self.precision = precision
        self.lr = float(lr)
        #: The factor on `lr` of the next updates (1: the paper's fixed rate; `agent.day.lr_scale` sets it per
        #: update under `learn.lr_schedule: cosine`).
        self.lr_scale = 1.0
        self.optimizer: torch.optim.Optimizer = (
            DQNRMSprop(self.online.parameters(), lr=lr, decay=rms_decay, eps=rms_eps) if optimizer == "rmsprop"
            else DQNAdam(self.online.parameters(), lr=lr))
        self.updates = 0
        #: The horizon H of the averaged weights the robot acts with (0: the paper's, it acts with `online`).
        self.average_updates = int(average_updates)
        #: The number k of day-end online networks the robot acts with the mean of (0: the paper's).
        self.average_days = int(average_days)
        #: The online weights at the end of each of the last k learn days, oldest first (`close_day`).
        self.day_ends: list[dict[str, torch.Tensor]] = []
        #: The average of the online weights over the updates (`weight_average`) or of the last k day ends
        #: (`close_day`); None unless H > 0 or k > 0.
        self.average: nn.Module | None = None
        if self.average_updates or self.average_days:
            self.average = copy.deepcopy(self.online)
            self.average.requires_grad_(False)

    @property
    def acting(self) -> nn.Module:
        """The network the robot acts and is evaluated with: the averaged weights under `agent.weight_average`,
        else (the paper's) the online network."""
        return self.online if self.average is None else self.average

    @torch.no_grad()
    def weight_average(self) -> None:
        """Fold the online weights after update `updates` = k into the average: alpha_k = max(1/H, 1/k)."""
        if not self.average_updates:
            return
        alpha = max(1.0 / self.average_updates, 1.0 / max(self.updates, 1))
        avg = self.average.state_dict()
        for name, v in self.online.state_dict().items():
            if avg[name].is_floating_point():
                avg[name].lerp_(v, alpha)
            else:
                avg[name].copy_(v)

    @torch.no_grad()
    def close_day(self) -> None:
        """The end of a learn day: under `agent.average_days` k, keep the online weights as a day end and set the
        acting weights to the mean of the last k day ends (fewer on the first days)."""
        if not self.average_days:
            return
        now = {k: v.detach().clone() for k, v in self.online.state_dict().items()}
        self.day_ends = [*self.day_ends, now][-self.average_days:]
        self._mean_of_day_ends()

    def _mean_of_day_ends(self) -> None:
        avg = self.average.state_dict()
        for name, v in avg.items():
            if v.is_floating_point():
                v.copy_(torch.stack([d[name].float() for d in self.day_ends]).mean(0))
            else:
                v.copy_(self.day_ends[-1][name])

    def autocast(self) -> torch.autocast:
        """The autocast context of the forward passes (disabled for fp32)."""
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.precision == "bf16")

    def sync_target(self) -> None:
        """Copy the online weights into the target network (the update_target stage)."""
        self.target.load_state_dict(self.online.state_dict())

    @torch.no_grad()
    def target_max_q(self, s_next: torch.Tensor) -> torch.Tensor:
        """max_a' Q_target,t(s', a') [B, T] (float32) at every time step t of the target network.

        The target network changes only at `sync_target` (once per day, or every `target_sync_every` updates of
        the day), so until the next copy a caller may keep these values per experience and pass them back as
        the batch's "q_next_max" (the learn stage does).
        """
        with self.autocast():
            q_next = self.target(s_next.to(self.device)).q.float()
        return q_next.max(dim=-1).values

    def td_target(self, r: torch.Tensor, s_next: torch.Tensor | None = None,
                  q_next_max: torch.Tensor | None = None, discount: torch.Tensor | None = None) -> torch.Tensor:
        """y [B, T] = r + gamma * max_a' Q_target,t(s', a'), from s' or from given max_a' Q_target values;
        with `discount` [B] (an n-step return's gamma^m) in place of gamma."""
        if q_next_max is None:
            if s_next is None:
                raise ValueError("td_target needs s_next or q_next_max")
            q_next_max = self.target_max_q(s_next)
        q_next_max = q_next_max.to(self.device, torch.float32)
        if discount is None:
            return r.float().unsqueeze(1) + self.gamma * q_next_max
        return r.float().unsqueeze(1) + discount.to(self.device, torch.float32).unsqueeze(1) * q_next_max

    def update(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        """One minibatch update; batch: "s", "s_next" float [B, 8, 198, 198], "a" int64 [B], "r" float [B] (the
        world's reward; `learning_reward` charges the gesture cost, if any).

        Instead of "s_next" the batch may carry "q_next_max" [B, T]: `target_max_q` of the same s', computed
        earlier with the same target weights (the learn stage's per-experience cache). With gamma = 0
        neither is needed. With "r_seq", "a_seq", "n_steps" (`ReplayMemory.n_step`; then s' is step i + m) y is
        the n-step return (`n_step_return`).

        Returns td_loss (the summed Huber loss minimised), mean_abs_td (|delta| averaged over the terms),
        clipped_fraction (terms with |delta| > 1), mean_max_q (max_a Q(s, a) at step 8, batch mean) and
        grad_clamped_fraction (gradient entries clamped to +-grad_clip).
        """
        s = batch["s"].to(self.device)
        a = batch["a"].to(self.device, torch.int64)
        r = learning_reward(batch["r"].to(self.device, torch.float32), a, self.gesture_cost)
        discount = None
        if "r_seq" in batch and self.gamma > 0:
            r, discount = n_step_return(batch["r_seq"].to(self.device), batch["a_seq"].to(self.device),
                                        batch["n_steps"].to(self.device), self.gamma, self.gesture_cost)
        self.online.train()
        with self.autocast():
            out = self.online(s)
        q = out.q.float()  # [B, T, 4]
        q_sa = q.gather(-1, a.view(-1, 1, 1).expand(-1, q.shape[1], 1)).squeeze(-1)  # [B, T]
        # With gamma = 0 the target network's term vanishes: skip its forward pass.
        if self.gamma > 0:
            y = self.td_target(r, batch.get("s_next"), batch.get("q_next_max"), discount)
        else:
            y = r.float().unsqueeze(1).expand_as(q_sa)
        if self.loss_steps == "last":
            q_sa, y = q_sa[:, -1:], y[:, -1:]
        delta = q_sa - y
        loss = F.huber_loss(q_sa, y, reduction="sum", delta=1.0)
        with torch.no_grad():  # before the step: q may alias parameters
            metrics = {
                "td_loss": float(loss),
                "mean_abs_td": float(delta.abs().mean()),
                "clipped_fraction": float((delta.abs() > 1).float().mean()),
                "mean_max_q": float(q[:, -1].max(dim=-1).values.mean()),
                **learning_signs(q[:, -1], out.attention, out.gate_saturation, out.feature_scale),
            }
            before = {name: p.detach().clone() for name, p in self.online.named_parameters()}
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        n_grad, n_clamped = 0, 0
        for p in self.online.parameters():
            if p.grad is not None:
                n_grad += p.grad.numel()
                n_clamped += int((p.grad.abs() > self.grad_clip).sum())
                p.grad.clamp_(-self.grad_clip, self.grad_clip)
        for group in self.optimizer.param_groups:
            group["t"] = self.updates + 1  # Adam's bias correction (DQNRMSprop ignores it)
            group["lr"] = self.lr * self.lr_scale
        self.optimizer.step()
        self.updates += 1
        self.weight_average()
        metrics["grad_clamped_fraction"] = n_clamped / max(n_grad, 1)
        metrics["update_ratio"] = update_ratios(before, dict(self.online.named_parameters()))
        return metrics

    def state(self) -> dict[str, torch.Tensor]:
        """This stream's part of `DualStreamAgent.state()`: a snapshot (copies, so later updates do not alter
        it) of the online and target networks, the optimizer buffers and the update counter, as a flat
        {name: contiguous CPU tensor} dict: "online.<param>", "target.<param>", "optim.g.<param>",
        "optim.g2.<param>" (keyed by the online parameter's name), "updates", under `agent.weight_average` or
        `agent.average_days` "average.<param>", and under `agent.average_days` "day_end.<i>.<param>" (i = 0 the
        oldest)."""
        out: dict[str, torch.Tensor] = {}
        for prefix, net in self._networks():
            for k, v in net.state_dict().items():
                out[f"{prefix}.{k}"] = v.detach().cpu().contiguous().clone()
        for name, p in self.online.named_parameters():
            st = self.optimizer.state.get(p)
            if st:
                out[f"optim.g.{name}"] = st["g"].cpu().contiguous().clone()
                out[f"optim.g2.{name}"] = st["g2"].cpu().contiguous().clone()
        out["updates"] = torch.tensor(self.updates, dtype=torch.int64)
        for i, snap in enumerate(self.day_ends):
            out.update({f"day_end.{i}.{k}": v.cpu().contiguous().clone() for k, v in snap.items()})
        return out

    def _networks(self) -> list[tuple[str, nn.Module]]:
        nets = [("online", self.online), ("target", self.target)]
        return nets if self.average is None else [*nets, ("average", self.average)]

    def load_state(self, flat: dict[str, torch.Tensor]) -> None:
        """Restore `state()`; training then continues bit-identically (fp32 CPU). ValueError naming the
        first missing or unexpected keys. Under `agent.weight_average` or `agent.average_days` a state without an
        average (one saved by a learner that acted with its online network, e.g. the day a campaign was forked
        from) starts the average at its online weights, with no day ends."""
        flat = dict(flat)
        if self.average is not None and not any(k.startswith("average.") for k in flat):
            flat.update({f"average.{k[len('online.'):]}": v for k, v in flat.items() if k.startswith("online.")})
        n_day_ends = len({k.split(".", 2)[1] for k in flat if k.startswith("day_end.")}) if self.average_days else 0
        net_keys = list(self.online.state_dict())
        expected = ({f"{pre}.{k}" for pre, net in self._networks() for k in net.state_dict()} | {"updates"}
                    | {f"day_end.{i}.{k}" for i in range(n_day_ends) for k in net_keys})
        names = dict(self.online.named_parameters())
        optim_keys = {k for k in flat if k.startswith("optim.")}
        missing = sorted(expected - set(flat))
        unexpected = sorted(set(flat) - expected - optim_keys)
        bad_optim = sorted(k for k in optim_keys if k.split(".", 2)[2] not in names)
        if missing or unexpected or bad_optim:
            extra = (unexpected + bad_optim)[:3]
            raise ValueError(f"learner state: missing keys {missing[:3]}, unexpected keys {extra}")
        for prefix, net in self._networks():
            net.load_state_dict({k: flat[f"{prefix}.{k}"] for k in net.state_dict()})
        self.optimizer.state.clear()
        for name, p in names.items():
            if f"optim.g.{name}" in flat:
                g = torch.empty_like(p).copy_(flat[f"optim.g.{name}"])
                g2 = torch.empty_like(p).copy_(flat[f"optim.g2.{name}"])
                self.optimizer.state[p] = {"g": g, "g2": g2}
        self.updates = int(flat["updates"])
        self.day_ends = [{k: flat[f"day_end.{i}.{k}"].clone() for k in net_keys} for i in range(n_day_ends)]
        self.day_ends = self.day_ends[-self.average_days:] if self.average_days else []

