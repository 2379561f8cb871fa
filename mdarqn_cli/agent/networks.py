"""The two Q-networks of one modality stream (paper section IV, Fig. 2; DESIGN.md section 4).

* `MDARQNStream`: conv trunk -> soft attention (eq. 6) -> LSTM (eq. 3-5) over the 8 frames, one frame per
  time step, Q-values on h_t at every step.
* `MDQNStream`: the baseline of the authors' MDQN code: the 8 frames as 8 input channels.

Weights use PyTorch's default initialisation, uniform in +-1/sqrt(fan_in) for weights and biases, which
is also Torch7's default (the authors' framework). Build the modules under a seeded generator (see
`agent.agent`) for a deterministic initialisation.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from mdarqn_cli.constants import CROP, FRAMES, GRID, N_ACTIONS

#: D: the size of each of the L = 49 trunk feature vectors a_l, and the attention and LSTM hidden sizes.
FEATURES = 256
HIDDEN = 256
#: A gate pre-activation beyond +-4 is saturated: sigmoid's slope there is below 0.018 (0.25 at 0), tanh's
#: below 0.0014 (1 at 0), so almost no gradient passes and h_t hardly depends on z_t.
SATURATED = 4.0
#: `input_norm` (a named deviation, `agent.input_norm`; not in the paper): added to a frame's standard deviation
#: before dividing by it (`standardise_frames`), so a nearly uniform frame is not blown up to noise. Grey crops of
#: the simulated world spread by 0.11 within a frame on average ([0, 1] input; depth's by 0.31).
FRAME_STD_FLOOR = 0.02


@dataclass
class StreamOutput:
    """What a stream returns for a batch of states.

    q: [B, 8, 4] for MDARQN (Q at each of the 8 time steps; the action is chosen from step 8), [B, 1, 4]
    for MDQN. attention: the softmax weights beta, [B, 8, 7, 7] (uniform 1/49 without attention), or None.
    """

    q: torch.Tensor
    attention: torch.Tensor | None
    #: MDARQN only (None for MDQN), detached 0-dim tensors for the learning signs (issue 11): the share of the
    #: LSTM's gate pre-activations with |x| > `SATURATED` over the batch and the 8 steps, and the mean |z_t|
    #: of the attention's glimpse that feeds the LSTM.
    gate_saturation: torch.Tensor | None = None
    feature_scale: torch.Tensor | None = None


#: `downsample` (a named deviation, `agent.downsample`; 1 is the paper's network): the crop mean-pooled k x k
#: before the trunk, whose four convolutions are resized so that the grid stays 7x7 feature vectors of D channels
#: (the attention, LSTM, Q head, gaze steering and overlays see the same shapes). k -> (out, kernel, stride,
#: padding) per layer.
TRUNKS: dict[int, tuple[tuple[int, int, int, int], ...]] = {
    1: ((16, 9, 3, 0), (32, 8, 2, 0), (64, 7, 2, 0), (FEATURES, 6, 1, 0)),  # 198 -> 64 -> 29 -> 12 -> 7
    2: ((16, 5, 2, 0), (32, 4, 2, 0), (64, 5, 2, 0), (FEATURES, 4, 1, 0)),  # 99 -> 48 -> 23 -> 10 -> 7
    3: ((16, 4, 2, 0), (32, 4, 2, 0), (64, 3, 2, 0), (FEATURES, 3, 1, 1)),  # 66 -> 32 -> 15 -> 7 -> 7
}


def conv_trunk(downsample: int = 1) -> nn.Sequential:
    """The paper's trunk (`downsample` 1): 16@9x9 s3, 32@8x8 s2, 64@7x7 s2, 256@6x6 s1, ReLU after each:
    1x198x198 -> 64 -> 29 -> 12 -> 7. With `downsample` k in `TRUNKS`, the trunk for a (198 / k)^2 input."""
    if downsample not in TRUNKS:
        raise ValueError(f"downsample must be one of {sorted(TRUNKS)}, got {downsample!r}")
    layers: list[nn.Module] = []
    channels = 1
    for out, kernel, stride, padding in TRUNKS[downsample]:
        layers += [nn.Conv2d(channels, out, kernel, stride=stride, padding=padding), nn.ReLU()]
        channels = out
    return nn.Sequential(*layers)


class SoftAttention(nn.Module):
    """Eq. 6: alpha_l = w^T tanh(W_a a_l + b_a + W_h h_{t-1}) + b; beta = softmax(alpha); z = sum beta_l a_l.

    The scalar b shifts every alpha_l alike, so softmax cancels it and its gradient is zero; it is kept for
    fidelity to eq. 6 (and the parameter count).
    """

    def __init__(self) -> None:
        super().__init__()
        self.W_a = nn.Linear(FEATURES, HIDDEN)  # carries b_a
        self.W_h = nn.Linear(HIDDEN, HIDDEN, bias=False)
        self.w = nn.Linear(HIDDEN, 1)  # carries b

    def project(self, a: torch.Tensor) -> torch.Tensor:
        """W_a a_l + b_a for every location of every time step at once (it does not depend on h)."""
        return self.W_a(a)

    def forward(self, a: torch.Tensor, wa: torch.Tensor,
                h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """a, wa: [B, 49, D]; h: [B, H] -> (z [B, D], beta [B, 49])."""
        alpha = self.w(torch.tanh(wa + self.W_h(h).unsqueeze(1))).squeeze(-1)
        beta = torch.softmax(alpha.float(), dim=-1)
        z = torch.bmm(beta.to(a.dtype).unsqueeze(1), a).squeeze(1)
        return z, beta


class LSTM(nn.Module):
    """Eq. 3-5: [i f o g] = W [z_t; h_{t-1}] + b; c_t = f*c_{t-1} + i*g; h_t = o*tanh(c_t).

    One bias per gate, as in the paper (torch's LSTMCell carries two); one matrix product per step. Written
    out rather than `nn.LSTMCell` so that bf16 autocast treats it like every other Linear.
    """

    def __init__(self) -> None:
        super().__init__()
        self.gates = nn.Linear(FEATURES + HIDDEN, 4 * HIDDEN)

    def forward(self, z: torch.Tensor, h: torch.Tensor, c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h, c, _ = self.step(z, h, c)
        return h, c

    def step(self, z: torch.Tensor, h: torch.Tensor,
             c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """`forward`, also returning the gate pre-activations W [z_t; h_{t-1}] + b [B, 4H]."""
        pre = self.gates(torch.cat([z, h.to(z.dtype)], dim=-1))
        i, f, o, g = pre.chunk(4, dim=-1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        return h, c, pre


class MDARQNStream(nn.Module):
    """One MDARQN stream (paper IV): trunk, attention, LSTM, Q head; trained independently per modality.

    attention=False is the `--no-attention` ablation: beta fixed to 1/49 (z_t is the mean of the a_l), the
    same trunk and LSTM, and no attention parameters at all. q_head_relu: the paper puts a ReLU between
    h_t and the Linear(256, 4); the authors' code omits it.

    feature_norm (a named deviation, `agent.feature_norm`; not in the paper): every a_l is layer-normalised
    over its D channels, a_l <- gamma * (a_l - mean) / sqrt(var + 1e-5) + beta, before eq. 6 weighs it. At
    PyTorch's default initialisation the trunk's output is about 1e-2 in size (issue 11), so the LSTM's gates
    hardly depend on z_t; normalised, z_t is O(1) from the first update.

    input_norm (a named deviation, `agent.input_norm`, which gives it to the grey stream; not in the paper): every
    frame is standardised by its own mean and spread before the trunk (`standardise_frames`), instead of the
    paper's [0, 1] input. No parameter and no state: the weights files keep their keys; their metadata names it.

    downsample (a named deviation, `agent.downsample`; not in the paper): the 198x198 crop is mean-pooled k x k
    and the trunk is the one `TRUNKS` sizes for it, so the 7x7 grid of attention locations is unchanged. At k 3
    the trunk's convolutions cost about a seventh of the paper's (10 M multiply-adds a frame against 76 M).

    dueling (a named deviation, `agent.dueling`; not in the paper, Wang et al. 2016): Q(s, a) = V(s) + A(s, a) -
    mean_a A(s, a), a one-output `value_head` beside the four-output `q_head` (then the advantages), both on the
    same (ReLU of) h_t (`dueling_q`). Every TD error then moves V, where the paper's head moves only the taken
    action's output: a value level that every action shares and that drifts from day to day (the uncorrected n-step
    returns' exploration penalties) no longer has to be tracked by each action's output on its own samples.
    """

    def __init__(self, attention: bool = True, q_head_relu: bool = True, feature_norm: bool = False,
                 input_norm: bool = False, downsample: int = 1, dueling: bool = False) -> None:
        super().__init__()
        self.input_norm = bool(input_norm)
        self.downsample = int(downsample)
        self.use_attention = attention
        self.q_head_relu = q_head_relu
        self.trunk = conv_trunk(self.downsample)
        self.feature_norm = nn.LayerNorm(FEATURES) if feature_norm else None
        self.attention = SoftAttention() if attention else None
        self.lstm = LSTM()
        self.q_head = nn.Linear(HIDDEN, N_ACTIONS)
        # built last, so that every other parameter draws the same initial values with or without it
        self.value_head = nn.Linear(HIDDEN, 1) if dueling else None
        # channels_last makes the trunk's convolutions about 1.5x faster on this CPU (FACTS.md).
        self.trunk.to(memory_format=torch.channels_last)

    def forward(self, x: torch.Tensor, prepared: bool = False) -> StreamOutput:
        """x: [B, 8, 198, 198] in [0, 1] -> q [B, 8, 4], attention [B, 8, 7, 7]. With `prepared`, x is already
        what the trunk sees, `prepare_frames(x, self.input_norm, self.downsample)` ([B, 8, 198 / k, 198 / k]).

        The trunk runs once over all B*8 frames; the LSTM state is zero at the first frame of every state.
        """
        b, t = x.shape[0], x.shape[1]
        side = CROP // self.downsample if prepared else CROP
        if x.shape[1:] != (FRAMES, side, side):
            raise ValueError(f"MDARQNStream expects [B, {FRAMES}, {side}, {side}]"
                             f"{' (prepared)' if prepared else ''}, got {list(x.shape)}")
        frames = x if prepared else prepare_frames(x, self.input_norm, self.downsample)
        side = CROP // self.downsample
        feat = self.trunk(frames.reshape(b * t, 1, side, side).contiguous(memory_format=torch.channels_last))
        a = feat.flatten(2).transpose(1, 2).reshape(b, t, GRID * GRID, FEATURES).contiguous()
        if self.feature_norm is not None:
            a = self.feature_norm(a).to(feat.dtype)
        wa = self.attention.project(a) if self.attention is not None else None
        h = a.new_zeros(b, HIDDEN, dtype=torch.float32)
        c = a.new_zeros(b, HIDDEN, dtype=torch.float32)
        qs, betas = [], []
        saturated = x.new_zeros((), dtype=torch.float32)
        z_abs = x.new_zeros((), dtype=torch.float32)
        # unbind, not a[:, step]: the backward of 8 selects fills and adds 8 full-size zero gradients of
        # a and of wa (about a fifth of a bf16 update); unbind's backward stacks the 8 slices once.
        a_t = a.unbind(1)
        wa_t = wa.unbind(1) if wa is not None else None
        for step in range(t):
            if self.attention is not None:
                z, beta = self.attention(a_t[step], wa_t[step], h)
            else:
                z = a_t[step].mean(dim=1)
                beta = torch.full((b, GRID * GRID), 1.0 / (GRID * GRID), dtype=torch.float32, device=x.device)
            h, c, pre = self.lstm.step(z, h, c)
            with torch.no_grad():
                saturated += (pre.detach().abs() > SATURATED).float().mean()
                z_abs += z.detach().abs().float().mean()
            qs.append(dueling_q(self, torch.relu(h) if self.q_head_relu else h))
            betas.append(beta)
        q = torch.stack(qs, dim=1).float()
        attention = torch.stack(betas, dim=1).reshape(b, t, GRID, GRID)
        return StreamOutput(q=q, attention=attention, gate_saturation=saturated / t, feature_scale=z_abs / t)


def dueling_q(net: nn.Module, h: torch.Tensor) -> torch.Tensor:
    """The Q head on h [B, 256]: the paper's Linear(256, 4), or with a `value_head` (`agent.dueling`) the
    dueling head V(h) + A(h) - mean(A(h)), A being `q_head`'s four outputs."""
    adv = net.q_head(h)
    value_head = getattr(net, "value_head", None)
    if value_head is None:
        return adv
    return value_head(h) + adv - adv.mean(dim=-1, keepdim=True)


class MDQNStream(nn.Module):
    """The MDQN baseline stream (authors' MDQN code): 8 frames as channels, conv/pool x3, two Linear layers.

    conv 16@9x9 s3 pad 1 -> ReLU -> maxpool 2 (198 -> 64 -> 32); 32@5x5 -> ReLU -> maxpool 2 (28 -> 14);
    64@5x5 -> ReLU -> maxpool 2 (10 -> 5); Linear(64*5*5 = 1600, 256) -> ReLU -> Linear(256, 4).
    """

    def __init__(self, input_norm: bool = False) -> None:
        super().__init__()
        self.input_norm = bool(input_norm)
        self.features = nn.Sequential(
            nn.Conv2d(FRAMES, 16, 9, stride=3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(16, 32, 5), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(32, 64, 5), nn.ReLU(), nn.MaxPool2d(2),
        )
        self.head = nn.Sequential(nn.Linear(64 * 5 * 5, 256), nn.ReLU(), nn.Linear(256, N_ACTIONS))
        self.features.to(memory_format=torch.channels_last)

    def forward(self, x: torch.Tensor) -> StreamOutput:
        """x: [B, 8, 198, 198] in [0, 1] -> q [B, 1, 4] (one time step), attention None."""
        if x.shape[1:] != (FRAMES, CROP, CROP):
            raise ValueError(f"MDQNStream expects [B, {FRAMES}, {CROP}, {CROP}], got {list(x.shape)}")
        x = standardise_frames(x) if self.input_norm else x
        feat = self.features(x.contiguous(memory_format=torch.channels_last))
        # Flatten in (channel, row, column) order whatever the memory format, as Torch7's View did.
        q = self.head(feat.contiguous().flatten(1))
        return StreamOutput(q=q.float().unsqueeze(1), attention=None)


def prepare_frames(x: torch.Tensor, input_norm: bool, downsample: int) -> torch.Tensor:
    """What MDARQN's trunk sees of x [B, 8, 198, 198] in [0, 1]: each frame standardised (`input_norm`,
    `standardise_frames`), then mean-pooled k x k (`downsample`): [B, 8, 198 / k, 198 / k]. No parameters, and
    each frame's result depends on that frame alone, so it may be computed ahead (`MDARQNStream(prepared=True)`)."""
    frames = standardise_frames(x) if input_norm else x
    if downsample > 1:
        b, t = x.shape[0], x.shape[1]
        side = CROP // downsample
        frames = nn.functional.avg_pool2d(frames.reshape(b * t, 1, CROP, CROP), downsample).reshape(b, t, side, side)
    return frames


def standardise_frames(x: torch.Tensor) -> torch.Tensor:
    """x [B, T, H, W] with each frame standardised by its own statistics: (x - mean) / (std + FRAME_STD_FLOOR),
    mean and (unbiased) std over the frame's H x W pixels. The scene's lighting and shades, which vary from one
    simulated episode to the next and decide no label, then no longer set the level the trunk sees."""
    mean = x.mean(dim=(-2, -1), keepdim=True)
    std = x.std(dim=(-2, -1), keepdim=True)
    return (x - mean) / (std + FRAME_STD_FLOOR)


#: The modalities `agent.input_norm` standardises (the grey stream only: depth's frames already spread three times as
#: much, README "Grey frames standardised").
INPUT_NORM_MODALITIES: tuple[str, ...] = ("gray",)


def input_norm_for(modality: str, input_norm: bool) -> bool:
    """Whether the stream of `modality` standardises its frames when `agent.input_norm` is `input_norm`."""
    return bool(input_norm) and modality in INPUT_NORM_MODALITIES


def make_stream(model: str = "mdarqn", attention: bool = True, q_head_relu: bool = True,
                feature_norm: bool = False, input_norm: bool = False, downsample: int = 1,
                dueling: bool = False) -> nn.Module:
    """The network of one stream by name: "mdarqn" (with or without attention) or "mdqn". `input_norm`: each
    frame standardised by its own statistics (`standardise_frames`); `downsample`: MDARQN's crop pooled k x k
    before a trunk sized for it (`TRUNKS`); `dueling`: MDARQN's Q head split into value and advantages
    (`dueling_q`)."""
    if model == "mdarqn":
        return MDARQNStream(attention=attention, q_head_relu=q_head_relu, feature_norm=feature_norm,
                            input_norm=input_norm, downsample=downsample, dueling=dueling)
    if model == "mdqn":
        if dueling:
            raise ValueError("dueling is for the MDARQN stream only")
        if feature_norm:
            raise ValueError("feature_norm is for the MDARQN stream only")
        if downsample != 1:
            raise ValueError("downsample is for the MDARQN stream only")
        return MDQNStream(input_norm=input_norm)
    raise ValueError(f"unknown model {model!r} (expected 'mdarqn' or 'mdqn')")
