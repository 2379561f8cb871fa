"""`mdarqn env probe`: can the project's own network learn this world's labels from its frames? (issue 10)

The check to run before a 14-day campaign. Simulated steps are gathered under a mixed behaviour (the
oracle's best action half of the time, a uniform random action otherwise) on training world seeds, and
under the same behaviour on held-out seeds for the test. Each MDARQN stream (grey, depth) is trained
supervised on the oracle's labels with step 8's Q head as the logits (paper IV: the action is chosen from
step 8), Adam, the centre crop the agent acts on: by default on its acceptable set (`target`), the issue's
first probe on its best action with cross-entropy. The streams' softmax outputs are
averaged; the report is Table I's accuracy, TPR and FPR of that choice on the held-out steps, beside the
best constant action on the same steps, and which of issue 10's targets they meet (`targets`: accuracy >= 0.85,
TPR >= 0.8, FPR <= 0.05, 0.25 above that constant). Nothing here touches a campaign.

**The defaults** (`DEFAULT_*`; issue 10 asks for its targets at the probe's default size, in <= 15 minutes on 2
cores): 9,600 training steps, 6 passes (1,800 updates a stream), trained on the acceptable set, the grey frames
standardised, MDARQN's crop pooled 3x3. Each is a deviation of the probe, not of any campaign (campaigns keep the
paper's network), and each is one measured before: the acceptable set because accuracy scores it and the best
action never names "look", acceptable wherever someone near faces the robot or not; the standardised grey frames
because the per-person shades otherwise leave the grey stream blind; the pooled crop because at the paper's size
the streams underfit within the time (0.3 of the paper's update time lets them see four times the worlds).
Chosen on a validation split (training seeds from 700,000, validation seeds from 850,000 on, never the held-out
ones): first the depth stream alone, fp32 (9,600 steps, 1,200 updates: 0.882 / TPR 0.876 / FPR 0.040; 4,800
steps, the same updates: 0.863 / 0.819 / 0.044), the defaults of 2026-12-23 (4 passes); then both streams fused,
bf16, two initialisations each: 4 passes 0.875 / 0.771 / 0.014 and 0.885 / 0.895 / 0.032, 6 passes 0.910 / 0.848
/ 0.016 and 0.905 / 0.848 / 0.010, so 6 passes since 2026-12-24. Then run once per held-out seed (README, "The
probe's defaults"). Until 2026-12-23 the defaults were `ISSUE_PROBE` (`--issue-probe`): 2,400 steps, 6 passes, the
best action, the paper's [0, 1] input and full crop; every probe figure before that date is that probe.

`hand_weight` (`--hand-weight W`, default 1) weighs each training step that TPR counts as a positive (a handshake
acceptable; with target "best", the best action) W times the others in the loss's mean (`hand_weights`), to trade
FPR for TPR. Measured on the same validation split at 4 passes (one initialisation; both streams fused): W 1
0.875 / 0.771 / 0.014, W 2 0.828 / 0.790 / 0.063, W 3 0.852 / 0.838 / 0.057: the depth stream's FPR rises to
0.14-0.15 and the fused FPR past its target for a TPR within the noise of one initialisation, so W stays 1. An
exponential moving average of the weights (decay 0.99, 0.995 or 0.998; one-off scripts, both initialisations)
scored no better than the weights themselves: lower at 4 passes (fused accuracy 0.763-0.877 against 0.875 and
0.885), within 0.002 in accuracy and up to 0.01 lower in TPR at 6 passes (0.998: 0.900 and 0.893). It is not an option.

Adam's learning rate is `--lr` (default 3e-4) throughout (`--schedule constant`, the default), or decays to 0 along
half a cosine (`cosine`), after a linear ramp over the first `--warmup` updates (default 0). Measured on a validation
split and on two seeds of held-out worlds (README, "The simulated world"), 1e-3 decayed gains on one seed (0.748
against 0.703), leaves both streams blind on the other (0.550 against 0.698) and, with a 50-update ramp, scores as
the default does (0.703 and 0.715): the default stays.

`target` (`--target`, default "acceptable"; "best" is the issue's definition) chooses what the streams are trained
to predict. "acceptable" (a measured deviation of the probe, not of any campaign) trains on the whole
acceptable set instead: the loss is -log P(the choice is acceptable) = -log sum_{a in A(s)} softmax(q)_a
(`acceptable_nll`), which is what the probe's accuracy scores. On the best action alone, a stream is also
taught distinctions that the scoring does not ask for, and that one modality shows far less than the other:
where someone stands near, facing the robot (best wave) or facing away (best wait), "look" is acceptable for
both, but cross-entropy on the best action never names it. A person facing the robot and the same person facing
away, 1.2 m ahead, differ in 27 % of the grey crop's pixels by 8 levels or more and in 29 % of the depth crop's by
15 mm or more (the face or the hair, the chest, the relaxed arms' forward bend), against 18 % and 19 % while the
torso was a box symmetric front to back. Measured on a validation split (README, "The simulated world").

`shift` (`--shift PX`, default 0) moves each training sample's 8-frame stack by a random offset of up to PX
pixels, as the campaign's random crops do (paper V-E), without their mirror. Measured on a validation split
(README, "The simulated world"), a 10-pixel shift helps most the offered-hand cue.

`input_norm` (`--input-norm`, the default; `--no-input-norm`: the paper's [0, 1] input) trains the campaign's
`agent.input_norm` variant: each grey frame standardised by its own mean and spread (`networks.standardise_frames`);
depth as it is.
`feature_norm` (`--feature-norm`, default off) trains the `agent.feature_norm` variant: every trunk feature vector
a_l layer-normalised before eq. 6 weighs it.

**How well each stream fits its own training steps** (`train_fit`): the same scores on `FIT_STEPS` training steps
drawn with the probe's seed, beside the held-out ones, per stream and per rule (a cue not fitted even on the steps
it was learnt from), and a verdict (`fit_verdict`). A network below the target
accuracy on the very steps it learnt from underfits: more worlds will not lift it, more updates or another learner
might. One far better on them than on held-out worlds overfits: more worlds would help. Measured on a validation
split (README, "The simulated world"): the depth stream at 900 updates on 4,800 steps fits 0.858 of them.

`model` and `attention` (`--model mdqn`, `--no-attention`; default the paper's MDARQN with attention) train the
paper's MDQN baseline (the 8 frames as input channels, then fully connected layers) or MDARQN without attention
(each glimpse the mean of the 49 feature vectors, the `--no-attention` ablation) on the same steps. Each stream's
report carries its attention's entropy on the held-out steps (`predict_with_attention`; ln 49 = 3.89 nats is
uniform, None without attention weights): where it stays near ln 49, the trained stream still averages over the
crop, and where in it a person stands, or which way they move over the 8 frames, reaches the LSTM only through
what each location's features hold. Measured on the default probe's depth stream (README, "The simulated
world"): 2.5-3.1 nats after its 450 updates over three initialisations (2.2-2.4 with `feature_norm`), and
attention fixed at uniform cost 0.017 accuracy on one: a near-uniform glimpse is not why the probe underfits.

`downsample` (`--downsample K`, default 3 for MDARQN, 1 for MDQN; 1 is the paper's full crop) trains the
`agent.downsample` variant: the crop mean-pooled K x K before a trunk sized for the same 7x7 grid: a learner update
at about half (K 2) or 0.3 (K 3) of the paper's time on these CPUs (`make bench`'s learner section times K 3 beside
the paper's). Measured on a validation split (README, "A smaller image"): at the probe's 450 updates it scores as
the paper's stream does, and with four times the worlds and eight times the updates (about 2.4 times the paper's 450
in time) the depth stream reaches 0.822, TPR 0.905, FPR 0.014 on the best action; on held-out worlds,
`--issue-probe --downsample 3 --steps 9600` scores 0.757 / 0.772 / 0.028 in 602 s (the issue's probe: 0.708 / 0.535 /
0.016). A pooled stream's frames are gathered as what its trunk sees (`gather(prepare=...)`,
`networks.prepare_frames`: standardised, then pooled, float32 66x66 at K 3): the same inputs to the last bit, in a
ninth of the pixels, so the default probe's 9,600 training steps take 2.7 GB instead of 9.0 GB of crops.

`sim` (`--config` / `--set env.sim.KEY=VALUE`, default the built-in world) probes a world variant, the world a
campaign config records; the report's `world` names the keys that differ from the built-in world's.
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from mdarqn_cli.config_sim import SimConfig
from mdarqn_cli.constants import CROP, DEFAULT_DEPTH_MAX_MM, FRAMES, HANDSHAKE, MODALITIES, N_ACTIONS
from mdarqn_cli.evaluation.metrics import table1_metrics

#: Training worlds come from here; the test's from calibration's held-out seeds.
TRAIN_BASE = 700_000
#: The probe's targets (issue 10): accuracy, handshake TPR, FPR on held-out steps, and the margin over the best
#: constant action there.
TARGET_ACCURACY, TARGET_TPR, TARGET_FPR, TARGET_ABOVE_CONSTANT = 0.85, 0.8, 0.05, 0.25
#: How many training steps `train_fit` scores (all of them when fewer), and the gap in accuracy between training
#: and held-out steps from which `fit_verdict` calls a stream overfitted.
FIT_STEPS = 600
OVERFIT_GAP = 0.1


@dataclass(frozen=True)
class ProbeData:
    """Frames of gathered steps (centre crops, or whole frames: `gather(full=True)`) with the oracle's labels."""

    frames: dict[str, np.ndarray]  # modality -> [N, 8, 198, 198] or [N, 8, 240, 320] (uint8 grey, uint16 depth mm)
    best: np.ndarray  # [N] int64
    acceptable: list[list[int]]
    action: np.ndarray | None = None  # [N] int64: the behaviour's action at each step
    success: np.ndarray | None = None  # [N] bool: that action was a handshake and it succeeded
    rule: np.ndarray | None = None  # [N] int64: which of task.py's rules (1-6) decided the label
    #: modality -> (input_norm, downsample) for the modalities whose frames are stored as what MDARQN's trunk sees
    #: (`networks.prepare_frames`; float32 [N, 8, 198 / k, 198 / k]): `gather(prepare=...)`
    prepared: dict[str, tuple[bool, int]] = field(default_factory=dict)


def _gather_part(seeds: list[int], episode: int, oracle_share: float, sim: dict | None, out: str,
                 full: bool = False, modalities: tuple[str, ...] = MODALITIES,
                 prepare: dict[str, tuple[bool, int]] | None = None) -> str:
    """One worker's part: `episode` steps per seed; writes an .npz of frames and labels, returns its path.
    Frames are the centre crops the agent acts on, or with `full` the whole 240x320 frames (for random crops);
    those of a modality in `prepare` are stored step by step as what MDARQN's trunk sees of the crop
    (`prepare_frames` with that (input_norm, downsample)), float32."""
    from mdarqn_cli.constants import HEIGHT, WIDTH
    from mdarqn_cli.data.augment import centre_box
    from mdarqn_cli.envs.sim import SimConfig, SocialInteractionEnv

    prepare = prepare or {}
    if full and prepare:
        raise ValueError("prepared frames are centre crops: not with full=True")
    x0, y0 = (0, 0) if full else centre_box()
    h, w = (HEIGHT, WIDTH) if full else (CROP, CROP)
    env = SocialInteractionEnv(SimConfig.from_dict(sim))
    n = len(seeds) * episode
    frames = {m: np.empty((n, FRAMES, h, w), np.uint8 if m == "gray" else np.uint16) for m in modalities
              if m not in prepare}
    frames.update({m: np.empty((n, FRAMES, CROP // k, CROP // k), np.float32) for m, (_, k) in prepare.items()})
    best = np.empty(n, np.int64)
    acc = np.zeros((n, N_ACTIONS), bool)
    action = np.empty(n, np.int64)
    success = np.zeros(n, bool)
    rule = np.zeros(n, np.int64)
    k = 0
    try:
        for seed in seeds:
            rng = np.random.default_rng(seed)
            obs, info = env.reset(seed=int(seed))
            for _ in range(episode):
                for m in modalities:
                    crop = obs[m][:, y0:y0 + h, x0:x0 + w]
                    frames[m][k] = _trunk_input(crop, m, *prepare[m]) if m in prepare else crop
                best[k], rule[k] = info["oracle"]["best"], info["rule"]
                acc[k, info["oracle"]["acceptable"]] = True
                a = int(info["oracle"]["best"]) if rng.random() < oracle_share else int(rng.integers(N_ACTIONS))
                obs, reward, _, truncated, info = env.step(a)
                action[k], success[k] = a, reward > 0  # only a successful handshake pays (paper V-C)
                k += 1
                if truncated:
                    obs, info = env.reset()
    finally:
        env.close()
    np.savez(out, best=best, acc=acc, action=action, success=success, rule=rule, **frames)
    return out


def _trunk_input(crop: np.ndarray, modality: str, input_norm: bool, downsample: int) -> np.ndarray:
    """One step's 8 centre crops as MDARQN's trunk sees them: [8, 198 / k, 198 / k] float32 (`prepare_frames`)."""
    import torch

    from mdarqn_cli.agent.networks import prepare_frames
    from mdarqn_cli.data.augment import to_network_input

    x = torch.from_numpy(to_network_input(crop[None], modality, DEFAULT_DEPTH_MAX_MM))
    return prepare_frames(x, input_norm, downsample)[0].numpy()


def gather(seeds: list[int], episode: int, *, oracle_share: float = 0.5, sim: dict | None = None,
           workers: int = 2, advance: Callable[[int], None] | None = None, full: bool = False,
           modalities: tuple[str, ...] = MODALITIES,
           prepare: dict[str, tuple[bool, int]] | None = None) -> ProbeData:
    """Steps from `seeds` (`episode` each), rendered in `workers` spawned processes (FACTS.md: spawn): the
    frames of `modalities`, centre-cropped, or with `full` whole (`_gather_part`). A modality in `prepare`
    (modality -> (input_norm, downsample)) is stored as its MDARQN trunk's input: at k 3 float32 66x66, a ninth of
    the pixels, 2.25 (grey) and 4.5 (depth) times less memory than the crops."""
    import multiprocessing as mp

    parts = [seeds[i::workers] for i in range(workers) if seeds[i::workers]]
    with tempfile.TemporaryDirectory(prefix="mdarqn-probe-") as tmp:
        paths = [str(Path(tmp) / f"part{i}.npz") for i in range(len(parts))]
        with ProcessPoolExecutor(len(parts), mp_context=mp.get_context("spawn")) as pool:
            futures = [pool.submit(_gather_part, p, episode, oracle_share, sim, path, full, tuple(modalities),
                                   prepare)
                       for p, path in zip(parts, paths, strict=True)]
            for f, p in zip(futures, parts, strict=True):
                f.result()
                if advance:
                    advance(len(p) * episode)
        loaded = [np.load(p) for p in paths]
        sizes = [len(z["best"]) for z in loaded]
        frames = {}
        for m in modalities:  # one part at a time into the whole: memory of the frames plus one part's
            first = loaded[0][m]
            frames[m] = np.empty((sum(sizes), *first.shape[1:]), first.dtype)
            at = 0
            for z, size in zip(loaded, sizes, strict=True):
                frames[m][at:at + size] = first if at == 0 else z[m]
                at += size
            del first
        best = np.concatenate([z["best"] for z in loaded])
        acc = np.concatenate([z["acc"] for z in loaded])
        action = np.concatenate([z["action"] for z in loaded])
        success = np.concatenate([z["success"] for z in loaded])
        rule = np.concatenate([z["rule"] for z in loaded])
    return ProbeData(frames=frames, best=best, acceptable=[list(np.nonzero(r)[0]) for r in acc],
                     action=action, success=success, rule=rule, prepared=dict(prepare or {}))


def take(data: ProbeData, idx: np.ndarray) -> ProbeData:
    """The steps `idx` of `data` (frames, labels and whatever else it holds)."""

    def pick(x: np.ndarray | None) -> np.ndarray | None:
        return None if x is None else x[idx]

    return ProbeData(frames={m: f[idx] for m, f in data.frames.items()}, best=data.best[idx],
                     acceptable=[data.acceptable[i] for i in idx], action=pick(data.action),
                     success=pick(data.success), rule=pick(data.rule), prepared=dict(data.prepared))


def fit_subset(n: int, seed: int, steps: int = FIT_STEPS) -> np.ndarray:
    """Sorted indices of `steps` of n training steps (all n when fewer), drawn with the probe's seed: the steps
    `train_fit` scores."""
    if n <= steps:
        return np.arange(n)
    return np.sort(np.random.default_rng([seed, 2]).choice(n, steps, replace=False))


def fit_verdict(train: float | None, held_out: float | None, target: float = TARGET_ACCURACY,
                gap: float = OVERFIT_GAP) -> str:
    """A stream's fit in words: below `target` on its own training steps it underfits (more worlds will not help);
    `gap` or more above its held-out accuracy there it overfits (more worlds would); else neither."""
    if train is None or held_out is None:
        return "not measured"
    words = []
    if train < target:
        words.append(f"underfits: {train:.3f} on its own training steps, below the target {target:g}")
    if round(train - held_out, 9) >= gap:  # accuracies are shares of steps: a gap of exactly 0.1 counts
        words.append(f"overfits: {train:.3f} on training steps against {held_out:.3f} held out")
    return "; ".join(words) or f"neither: {train:.3f} on training steps, {held_out:.3f} held out"


def targets(accuracy: float | None, tpr: float | None, fpr: float | None, best_constant: float) -> dict[str, Any]:
    """The held-out figures against the probe's targets: {"met": all of them, "missed": each one missed, in words}.
    An undefined figure (no step of its class) misses its target."""
    missed = []
    if accuracy is None or accuracy < TARGET_ACCURACY:
        missed.append(f"accuracy {_fmt(accuracy)} < {TARGET_ACCURACY:g}")
    if tpr is None or tpr < TARGET_TPR:
        missed.append(f"TPR {_fmt(tpr)} < {TARGET_TPR:g}")
    if fpr is None or fpr > TARGET_FPR:
        missed.append(f"FPR {_fmt(fpr)} > {TARGET_FPR:g}")
    if accuracy is None or round(accuracy - best_constant, 9) < TARGET_ABOVE_CONSTANT:
        missed.append(f"{_fmt(None if accuracy is None else accuracy - best_constant, sign=True)} over the best "
                      f"constant action < +{TARGET_ABOVE_CONSTANT:g}")
    return {"met": not missed, "missed": missed}


def _fmt(x: float | None, sign: bool = False) -> str:
    return "n/a" if x is None else (f"{x:+.3f}" if sign else f"{x:.3f}")


def inputs(frames: np.ndarray, modality: str, idx: np.ndarray) -> Any:
    """The network input of steps `idx`: crops scaled to [0, 1], or prepared frames (float32) as they are."""
    import torch

    from mdarqn_cli.data.augment import to_network_input

    if frames.dtype == np.float32:
        return torch.from_numpy(frames[idx])
    return torch.from_numpy(to_network_input(frames[idx], modality, DEFAULT_DEPTH_MAX_MM))


def _forward(net: Any, data: ProbeData, modality: str, x: Any) -> Any:
    """net(x), told when x is prepared; refuses frames prepared for another network than `net`."""
    if modality not in data.prepared:
        return net(x)
    if data.prepared[modality] != (getattr(net, "input_norm", None), getattr(net, "downsample", None)):
        raise ValueError(f"{modality} frames were prepared as (input_norm, downsample) {data.prepared[modality]}, "
                         f"not for this network")
    return net(x, prepared=True)


def translate(x: Any, dy: int, dx: int) -> Any:
    """x [T, H, W] (a torch tensor) moved down by dy and right by dx pixels, edges replicated: out[t, i, j] =
    x[t, clip(i - dy), clip(j - dx)]."""
    import torch

    h, w = x.shape[-2:]
    rows = torch.clamp(torch.arange(h) - dy, 0, h - 1)
    cols = torch.clamp(torch.arange(w) - dx, 0, w - 1)
    return x[..., rows[:, None], cols[None, :]]


def random_shift(x: Any, pixels: int, rng: np.random.Generator) -> Any:
    """Each sample's whole 8-frame stack of x [B, T, H, W] moved by its own (dy, dx), uniform in
    [-pixels, pixels]^2 (`translate`): the offset the campaign's random crops give (paper V-E), without the mirror."""
    import torch

    if pixels <= 0:
        return x
    offsets = rng.integers(-pixels, pixels + 1, size=(x.shape[0], 2))
    return torch.stack([translate(x[i], int(dy), int(dx)) for i, (dy, dx) in enumerate(offsets)])


#: The probe's defaults (issue 10 item 5: its targets at its default size, within 15 minutes on 2 cores), chosen on a
#: validation split and then run once per held-out seed (the module docstring, "The defaults"): 9,600 training
#: steps, 6 passes (1,800 updates a stream; 4 passes until 2026-12-24), trained on the acceptable set, the grey
#: frames standardised, MDARQN's crop pooled 3x3. The issue's own probe is `ISSUE_PROBE` (`env probe --issue-probe`).
DEFAULT_TRAIN_STEPS, DEFAULT_EPOCHS = 9600, 6
DEFAULT_TARGET, DEFAULT_INPUT_NORM, DEFAULT_DOWNSAMPLE = "acceptable", True, 3
#: The probe as issue 10 first specified it, the defaults before 2026-12-23: 2,400 steps, 6 passes, cross-entropy on
#: the best action, the paper's [0, 1] input and its full crop. Every probe figure measured before that date is this.
ISSUE_PROBE: dict[str, Any] = {"train_steps": 2400, "epochs": 6, "target": "best", "input_norm": False,
                               "downsample": 1}

#: Which stream `env probe --model` trains: the paper's MDARQN (with or without attention) or its MDQN baseline.
MODELS = ("mdarqn", "mdqn")
#: What `env probe --target` may train the streams on (the module docstring).
TARGETS = ("best", "acceptable")
#: How the learning rate moves over a stream's updates (`learning_rate`).
SCHEDULES = ("cosine", "constant")


def learning_rate(k: int, total: int, lr: float, schedule: str = "cosine", warmup: int = 0) -> float:
    """The learning rate of update k (0-based) of `total`: `lr` throughout ("constant"), or decayed from `lr`
    towards 0 along half a cosine, lr * (1 + cos(pi k / total)) / 2 ("cosine"): lr at the first update, lr / 2
    half-way, near 0 at the last, so the network the probe scores is not one wherever the last steps left it.
    With `warmup` W > 0 either is multiplied by min(1, (k + 1) / W): the first W updates ramp up linearly. Adam's
    first steps move every weight by about the learning rate whatever its gradient; at 1e-3 from the start, one
    initialisation's Q stopped varying across states within 40 updates (README, "The simulated world")."""
    if schedule not in SCHEDULES:
        raise ValueError(f"schedule must be one of {SCHEDULES}, got {schedule!r}")
    ramp = min(1.0, (k + 1) / warmup) if warmup > 0 else 1.0
    if schedule == "constant":
        return float(lr) * ramp
    return float(lr) * ramp * 0.5 * (1.0 + math.cos(math.pi * k / max(int(total), 1)))


def acceptable_mask(acceptable: list[list[int]]) -> np.ndarray:
    """[N, 4] bool: True where the action is in the step's acceptable set."""
    mask = np.zeros((len(acceptable), N_ACTIONS), bool)
    for i, a in enumerate(acceptable):
        mask[i, a] = True
    return mask


def acceptable_nll(logits: Any, mask: Any, weight: Any = None) -> Any:
    """Mean of -log sum_{a in A} softmax(logits)_a = logsumexp(logits) - logsumexp(logits over A), the negative
    log-probability that the softmax's choice is acceptable. With one acceptable action it is cross-entropy. With
    `weight` [B], the weighted mean sum_i w_i nll_i / sum_i w_i (torch's `cross_entropy(weight=...)` convention)."""
    import torch

    nll = torch.logsumexp(logits, -1) - torch.logsumexp(logits.masked_fill(~mask, float("-inf")), -1)
    return nll.mean() if weight is None else (weight * nll).sum() / weight.sum()


def hand_weights(data: ProbeData, target: str, hand_weight: float) -> np.ndarray:
    """[N] float32: `hand_weight` for each step that TPR counts as a positive, 1 elsewhere. A positive is a step
    whose acceptable set holds the handshake (target "acceptable", Table I's TPR) or whose best action is the
    handshake (target "best")."""
    if target == "acceptable":
        positive = acceptable_mask(data.acceptable)[:, HANDSHAKE]
    else:
        positive = np.asarray(data.best) == HANDSHAKE
    return np.where(positive, np.float32(hand_weight), np.float32(1.0)).astype(np.float32)


def train_stream(data: ProbeData, modality: str, *, epochs: int, batch: int, lr: float, seed: int,
                 precision: str, shift: int = 0, target: str = "best", input_norm: bool = False,
                 schedule: str = "constant", warmup: int = 0, model: str = "mdarqn", attention: bool = True,
                 feature_norm: bool = False, downsample: int = 1, hand_weight: float = 1.0,
                 advance: Callable[[int], None] | None = None) -> Any:
    """One stream (`model` "mdarqn", with or without `attention`, or the paper's MDQN baseline) trained on the
    oracle's labels with the last step's Q as logits (step 8 of MDARQN, MDQN's one): cross-entropy on the best
    action, or `acceptable_nll` on the acceptable set (target "acceptable"); with `shift`, each training sample
    is moved by a random offset of up to that many pixels (`random_shift`); `input_norm`: a grey stream standardises
    each frame (`networks.standardise_frames`); `feature_norm`: MDARQN's trunk features layer-normalised
    (`agent.feature_norm`); `downsample`: MDARQN's crop pooled k x k before a trunk sized for it
    (`agent.downsample`); Adam's learning rate follows `schedule` from `lr` (`learning_rate`); `hand_weight`: each
    step that TPR counts as a positive weighs that much in the loss's mean (`hand_weights`; 1: an unweighted mean)."""
    import torch

    from mdarqn_cli.agent.networks import input_norm_for, make_stream

    torch.manual_seed(seed)
    net = make_stream(model, attention=attention, feature_norm=feature_norm,
                      input_norm=input_norm_for(modality, input_norm), downsample=downsample)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    rng = np.random.default_rng(seed)
    shifts = np.random.default_rng([seed, 1])  # its own stream: the minibatch order is the same for any shift
    if target not in TARGETS:
        raise ValueError(f"target must be one of {TARGETS}, got {target!r}")
    if shift and modality in data.prepared:
        raise ValueError("a shift moves crops' pixels: not prepared (pooled) frames")
    n = len(data.best)
    total = epochs * (n // batch)
    k = 0
    labels = torch.from_numpy(data.best)
    mask = torch.from_numpy(acceptable_mask(data.acceptable))
    if not hand_weight > 0:
        raise ValueError(f"hand_weight must be > 0, got {hand_weight}")
    weight = None if hand_weight == 1 else torch.from_numpy(hand_weights(data, target, hand_weight))
    for _ in range(epochs):
        order = rng.permutation(n)
        for start in range(0, n - batch + 1, batch):
            idx = np.sort(order[start:start + batch])
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16"):
                x = random_shift(inputs(data.frames[modality], modality, idx), shift, shifts)
                logits = _forward(net, data, modality, x).q[:, -1].float()
            w = None if weight is None else weight[idx]
            if target == "acceptable":
                loss = acceptable_nll(logits, mask[idx], w)
            elif w is None:
                loss = torch.nn.functional.cross_entropy(logits, labels[idx])
            else:
                loss = (w * torch.nn.functional.cross_entropy(logits, labels[idx], reduction="none")).sum() / w.sum()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            for group in opt.param_groups:
                group["lr"] = learning_rate(k, total, lr, schedule, warmup)
            opt.step()
            k += 1
            if advance:
                advance(1)
    return net


def predict(net: Any, data: ProbeData, modality: str, precision: str, batch: int = 50) -> np.ndarray:
    """Softmax of the last step's Q [N, 4] for every step of `data`."""
    return predict_with_attention(net, data, modality, precision, batch)[0]


def predict_with_attention(net: Any, data: ProbeData, modality: str, precision: str,
                           batch: int = 50) -> tuple[np.ndarray, np.ndarray | None]:
    """`predict`, and each step's attention entropy [N] in nats (eq. 6's beta over the 49 locations, averaged
    over the 8 time steps; ln 49 = 3.89 is uniform), None for a network without attention weights.

    Near ln 49 the glimpse z_t is about the mean of the 49 feature vectors a_l, so the LSTM learns little of
    where in the crop something is, or of how it moves across the 8 frames."""
    import torch

    out, ent = [], []
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16"):
        for start in range(0, len(data.best), batch):
            idx = np.arange(start, min(start + batch, len(data.best)))
            res = _forward(net, data, modality, inputs(data.frames[modality], modality, idx))
            out.append(torch.softmax(res.q[:, -1].float(), -1))
            if res.attention is not None and getattr(net, "attention", None) is not None:
                beta = res.attention.float().flatten(2).clamp_min(1e-12)  # [B, T, 49]
                ent.append(-(beta * beta.log()).sum(-1).mean(-1))
    return torch.cat(out).numpy(), (torch.cat(ent).numpy() if ent else None)


def scores(chosen: np.ndarray, acceptable: list[list[int]]) -> dict[str, float | None]:
    """Accuracy, TPR and FPR of chosen actions against acceptable sets (Table I; handshake is positive)."""
    m = table1_metrics(chosen, acceptable)
    return {"accuracy": m["accuracy"], "tpr": m["tpr"], "fpr": m["fpr"]}


def chosen_counts(chosen: np.ndarray) -> list[int]:
    """How many test steps chose each action, [wait, look, wave, handshake]: a stream that chose one action at
    every step has learnt nothing of its frames, whatever its accuracy (which is then that constant's)."""
    return np.bincount(np.asarray(chosen, np.int64), minlength=N_ACTIONS).tolist()


def per_rule(chosen: np.ndarray, data: ProbeData) -> dict[str, dict[str, Any]]:
    """Accuracy of `chosen` on the steps each oracle rule decided (task.py's rules 1-6): which cue the
    network has not learnt to see. Keys are the rule numbers as strings (JSON objects)."""
    from mdarqn_cli.envs.sim.task import RULE_NAMES

    out: dict[str, dict[str, Any]] = {}
    for r, name in RULE_NAMES.items():
        idx = np.nonzero(data.rule == r)[0]
        hits = sum(int(chosen[i]) in data.acceptable[i] for i in idx)
        out[str(r)] = {"cue": name, "steps": len(idx), "accuracy": hits / len(idx) if len(idx) else None}
    return out


def default_downsample(model: str) -> int:
    """The pooling a probe of `model` trains with unless told: `DEFAULT_DOWNSAMPLE` for MDARQN, 1 for MDQN (whose
    layers are the authors', at full resolution)."""
    return DEFAULT_DOWNSAMPLE if model == "mdarqn" else 1


def probe_options(model: str = "mdarqn", issue_probe: bool = False, **given: Any) -> dict[str, Any]:
    """`train_steps`, `epochs`, `target`, `input_norm` and `downsample` for a probe of `model`: each one `given` (not
    None) as given, else `ISSUE_PROBE`'s with `issue_probe`, else the defaults (`DEFAULT_*`, `default_downsample`).
    MDQN is never pooled unless asked (and then refused by `probe`)."""
    unknown = set(given) - set(ISSUE_PROBE)
    if unknown:
        raise TypeError(f"unknown probe options {sorted(unknown)}")
    preset = ISSUE_PROBE if issue_probe else {
        "train_steps": DEFAULT_TRAIN_STEPS, "epochs": DEFAULT_EPOCHS, "target": DEFAULT_TARGET,
        "input_norm": DEFAULT_INPUT_NORM, "downsample": default_downsample(model)}
    return {k: preset[k] if given.get(k) is None else given[k] for k in preset}


def probe(train_steps: int = DEFAULT_TRAIN_STEPS, test_steps: int = 600, *, seed: int = 0, episode: int = 25,
          epochs: int = DEFAULT_EPOCHS, batch: int = 32, lr: float = 3e-4, schedule: str = "constant", warmup: int = 0,
          streams: tuple[str, ...] = MODALITIES, precision: str = "auto", shift: int = 0,
          target: str = DEFAULT_TARGET, input_norm: bool = DEFAULT_INPUT_NORM, model: str = "mdarqn",
          attention: bool = True, feature_norm: bool = False, downsample: int | None = None,
          hand_weight: float = 1.0, sim: dict | None = None, workers: int = 2,
          progress: Callable[..., Any] | None = None) -> dict[str, Any]:
    """Gather, train, score (the module docstring); returns the report of `mdarqn env probe --json`. `downsample`
    None: `default_downsample(model)`."""

    from mdarqn_cli.agent.networks import input_norm_for
    from mdarqn_cli.envs.sim.calibrate import held_out_seeds

    if downsample is None:
        downsample = default_downsample(model)
    if train_steps < batch or test_steps < 1:
        raise ValueError(f"need train_steps >= batch ({batch}) and test_steps >= 1")
    if target not in TARGETS:
        raise ValueError(f"target must be one of {TARGETS}, got {target!r}")
    if not hand_weight > 0:
        raise ValueError(f"hand_weight must be > 0, got {hand_weight}")
    if schedule not in SCHEDULES or not lr > 0 or warmup < 0:
        raise ValueError(f"need lr > 0, warmup >= 0 and schedule in {SCHEDULES}, got {lr}, {warmup}, {schedule!r}")
    if model not in MODELS or (model == "mdqn" and (not attention or feature_norm or downsample != 1)):
        raise ValueError(f"model must be one of {MODELS} (attention, downsample and feature_norm only for mdarqn), "
                         f"got {model!r}, attention={attention}, feature_norm={feature_norm}, downsample={downsample}")
    if precision == "auto":
        from mdarqn_cli.hardware import cpu_has_bf16

        precision = "bf16" if cpu_has_bf16() else "fp32"
    t0 = time.monotonic()
    # a pooled MDARQN stream's frames are kept as its trunk's input: a ninth of the pixels (`gather(prepare=...)`);
    # only the trained streams' frames are kept (one render gives both)
    prepare = ({m: (input_norm_for(m, input_norm), downsample) for m in streams}
               if model == "mdarqn" and downsample > 1 and not shift else None)
    n_train, n_test = -(-train_steps // episode), -(-test_steps // episode)
    bar = progress or (lambda *a, **k: nullcontext(SimpleNamespace(advance=lambda n=1: None)))
    with bar("probe: gather", total=(n_train + n_test) * episode) as b:
        train = gather([TRAIN_BASE + 1000 * seed + k for k in range(n_train)], episode, sim=sim,
                       workers=workers, advance=b.advance, prepare=prepare, modalities=tuple(streams))
        test = gather(held_out_seeds(n_test, seed), episode, sim=sim, workers=workers, advance=b.advance,
                      prepare=prepare, modalities=tuple(streams))
    updates = epochs * (len(train.best) // batch)
    fit = take(train, fit_subset(len(train.best), seed))
    probs: dict[str, np.ndarray] = {}
    fit_probs: dict[str, np.ndarray] = {}
    entropy: dict[str, float | None] = {}
    with bar("probe: train", total=updates * len(streams)) as b:
        for k, m in enumerate(streams):
            net = train_stream(train, m, epochs=epochs, batch=batch, lr=lr, seed=seed * 100 + k,
                               precision=precision, shift=shift, target=target, input_norm=input_norm,
                               schedule=schedule, warmup=warmup, model=model, attention=attention,
                               feature_norm=feature_norm, downsample=downsample, hand_weight=hand_weight,
                               advance=b.advance)
            probs[m], ent = predict_with_attention(net, test, m, precision)
            entropy[m] = None if ent is None else round(float(ent.mean()), 4)
            fit_probs[m] = predict(net, fit, m, precision)
    fused = np.mean([probs[m] for m in streams], axis=0).argmax(1)
    report: dict[str, Any] = scores(fused, test.acceptable)
    fit_fused = np.mean([fit_probs[m] for m in streams], axis=0).argmax(1)
    fit_scores = scores(fit_fused, fit.acceptable)
    constants = {a: scores(np.full(len(test.best), a), test.acceptable)["accuracy"] for a in range(N_ACTIONS)}
    report.update({
        "best_constant_accuracy": max(constants.values()),
        "chosen": chosen_counts(fused),
        "per_stream": {m: {**scores(probs[m].argmax(1), test.acceptable), "chosen": chosen_counts(probs[m].argmax(1)),
                           "attention_entropy": entropy[m]} for m in streams},
        "per_rule": per_rule(fused, test),
        "targets": targets(report["accuracy"], report["tpr"], report["fpr"], max(constants.values())),
        "train_fit": {**fit_scores, "steps": len(fit.best),
                      "verdict": fit_verdict(fit_scores["accuracy"], report["accuracy"]),
                      "per_stream": {m: scores(fit_probs[m].argmax(1), fit.acceptable) for m in streams},
                      "per_rule": per_rule(fit_fused, fit)},
        "train_steps": len(train.best), "test_steps": len(test.best), "updates_per_stream": updates,
        "precision": precision, "lr": lr, "schedule": schedule, "warmup": warmup, "shift_px": shift,
        "target": target, "input_norm": bool(input_norm), "model": model,
        "attention": bool(attention) and model == "mdarqn", "feature_norm": bool(feature_norm),
        "downsample": int(downsample), "hand_weight": float(hand_weight),
        "world": SimConfig.from_dict(sim).deviations(), "seconds": round(time.monotonic() - t0, 1),
    })
    return report

