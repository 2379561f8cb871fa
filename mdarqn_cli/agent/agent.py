"""The dual-stream agent: one independently trained stream per modality, fused Q-values (paper IV, V-D).

It owns the agent's one save format: `state()` / `load_state()`, a flat {name: tensor} dict of everything
a bit-exact resume needs, which callers store as safetensors. Its one projection for users is the weights
files: `save_weights(prefix, which)` writes each stream's online (or target) network to
f"{prefix}_{stream}.safetensors" with the model settings as metadata; `load_weights` checks them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from mdarqn_cli.agent.fusion import METHODS, fuse
from mdarqn_cli.agent.learner import StreamLearner
from mdarqn_cli.agent.networks import input_norm_for, make_stream
from mdarqn_cli.agent.policy import epsilon_greedy
from mdarqn_cli.constants import DEFAULT_DEPTH_MAX_MM, FRAMES, HEIGHT, MODALITIES, WIDTH
from mdarqn_cli.data.augment import centre_box, crop_batch, to_network_input
from mdarqn_cli.seeding import int_seed_for

WEIGHTS_FORMAT = "1"
#: `agent.fusion_weights`: "equal" (the paper's 1/2 each) or "handshake_auc" (`agent.reliability`).
FUSION_WEIGHTS: tuple[str, ...] = ("equal", "handshake_auc")
#: The state key of the stream weights ([gray, depth] in MODALITIES order), present once they are set.
STREAM_WEIGHTS_KEY = "fusion.stream_weights"
AttentionMaps = np.ndarray | None


@dataclass
class Decision:
    """One decision: the action, whether it was greedy, fused and per-stream step-8 Q, attention maps."""

    action: int
    greedy: bool
    q_fused: np.ndarray  # float32 [4]
    q: dict[str, np.ndarray]  # stream -> float32 [4]
    attention: dict[str, np.ndarray | None]  # stream -> float32 [8, 7, 7] (None for MDQN)


class DualStreamAgent:
    """Grey and depth streams (or one of them), each a `StreamLearner`, fused for acting (paper IV).

    `seed` initialises each stream's weights deterministically (stream k of MODALITIES draws from
    `int_seed_for(seed, 0, "init", k)`, so a stream's initial weights do not depend on which others exist)
    without touching torch's global generator.
    """

    def __init__(self, model: str = "mdarqn", attention: bool = True,
                 streams: tuple[str, ...] | list[str] = MODALITIES, fusion: str = "sum",
                 q_head_relu: bool = True, loss_steps: str = "all", lr: float = 2.5e-4, gamma: float = 0.99,
                 device: str = "cpu", precision: str = "fp32", seed: int = 0, rms_decay: float = 0.95,
                 rms_eps: float = 0.01, grad_clip: float = 5.0, optimizer: str = "rmsprop", gesture_cost: float = 0.0,
                 feature_norm: bool = False, input_norm: bool = False, fusion_weights: str = "equal",
                 downsample: int = 1, dueling: bool = False, weight_average: int = 0,
                 average_days: int = 0) -> None:
        streams = tuple(streams)
        if not streams or len(set(streams)) != len(streams) or not set(streams) <= set(MODALITIES):
            raise ValueError(f"streams must be distinct names from {MODALITIES}, got {streams}")
        if fusion not in METHODS:
            raise ValueError(f"unknown fusion method {fusion!r} (expected one of {', '.join(METHODS)})")
        if fusion_weights not in FUSION_WEIGHTS:
            raise ValueError(f"unknown fusion weights {fusion_weights!r} (expected one of {', '.join(FUSION_WEIGHTS)})")
        self.config = dict(model=model, attention=bool(attention), streams=list(streams), fusion=fusion,
                           q_head_relu=bool(q_head_relu), loss_steps=loss_steps, lr=float(lr),
                           gamma=float(gamma), device=str(device), precision=precision, seed=int(seed),
                           rms_decay=float(rms_decay), rms_eps=float(rms_eps), grad_clip=float(grad_clip))
        if optimizer != "rmsprop":  # the paper's optimiser leaves the metadata as it always was
            self.config["optimizer"] = optimizer
        if gesture_cost:  # likewise the paper's reward
            self.config["gesture_cost"] = float(gesture_cost)
        if feature_norm:  # likewise the paper's network
            self.config["feature_norm"] = True
        if input_norm:
            self.config["input_norm"] = True
        if fusion_weights != "equal":  # likewise the paper's fusion
            self.config["fusion_weights"] = fusion_weights
        if downsample != 1:  # likewise the paper's full crop
            self.config["downsample"] = int(downsample)
        if dueling:  # likewise the paper's Q head
            self.config["dueling"] = True
        if weight_average:  # likewise the paper's acting network (the online one)
            self.config["weight_average"] = int(weight_average)
        if average_days:  # likewise
            self.config["average_days"] = int(average_days)
        #: stream -> fusion weight (`agent.reliability`, set at the end of a learn day); None: 1/2 each (the
        #: paper's fusion, and a day-1 agent before its first learn day). Only a "handshake_auc" agent has them.
        self.fusion_weights = fusion_weights
        self.stream_weights: dict[str, float] | None = None
        self.streams = streams
        self.model = model
        self.fusion = fusion
        self.device = torch.device(device)
        self.learners: dict[str, StreamLearner] = {}
        for stream in streams:
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(int_seed_for(seed, 0, "init", MODALITIES.index(stream)))
                net = make_stream(model, attention=attention, q_head_relu=q_head_relu, feature_norm=feature_norm,
                                  input_norm=input_norm_for(stream, input_norm), downsample=downsample,
                                  dueling=dueling)
            self.learners[stream] = StreamLearner(net, lr=lr, gamma=gamma, loss_steps=loss_steps,
                                                  precision=precision, device=device, rms_decay=rms_decay,
                                                  rms_eps=rms_eps, grad_clip=grad_clip, optimizer=optimizer,
                                                  gesture_cost=gesture_cost, average_updates=weight_average,
                                                  average_days=average_days)

    # --- acting and evaluation -------------------------------------------------------------------------

    @staticmethod
    def _check(obs_batch: dict[str, np.ndarray], stream: str) -> np.ndarray:
        """The stream's frames, or ValueError unless they are uint8 grey / uint16 depth [B, 8, 240, 320]."""
        frames = obs_batch.get(stream)
        frames = None if frames is None else np.asarray(frames)
        want = np.uint8 if stream == "gray" else np.uint16
        if frames is None or frames.ndim != 4 or frames.shape[1:] != (FRAMES, HEIGHT, WIDTH) or frames.dtype != want:
            got = None if frames is None else f"{frames.dtype} {list(frames.shape)}"
            raise ValueError(f"observation {stream!r}: expected {np.dtype(want)} [B, {FRAMES}, {HEIGHT}, {WIDTH}], "
                             f"got {got}")
        return frames

    def _inputs(self, frames: np.ndarray, stream: str, depth_max_mm: int) -> torch.Tensor:
        b = frames.shape[0]
        cx, cy = centre_box()
        crops = crop_batch(frames, np.full(b, cx), np.full(b, cy), np.zeros(b, bool))
        return torch.from_numpy(to_network_input(crops, stream, depth_max_mm)).to(self.device)

    @torch.no_grad()
    def q_values(self, obs_batch: dict[str, np.ndarray], depth_max_mm: int = DEFAULT_DEPTH_MAX_MM,
                 batch_size: int = 32) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, AttentionMaps]]:
        """Greedy evaluation of [B, 8, 240, 320] observations with the acting networks (centre crop): the
        online networks, or under `agent.weight_average` / `agent.average_days` their averaged weights
        (`StreamLearner.acting`).

        Returns (fused [B, 4], stream -> step-8 Q [B, 4], stream -> attention [B, 8, 7, 7] or None).
        """
        frames = {s: self._check(obs_batch, s) for s in self.streams}
        n = frames[self.streams[0]].shape[0]
        q: dict[str, list[np.ndarray]] = {s: [] for s in self.streams}
        att: dict[str, list[np.ndarray] | None] = {s: [] for s in self.streams}
        for lo in range(0, n, batch_size):
            chunk = {s: frames[s][lo:lo + batch_size] for s in self.streams}
            for s in self.streams:
                learner = self.learners[s]
                net = learner.acting
                net.eval()
                with learner.autocast():
                    out = net(self._inputs(chunk[s], s, depth_max_mm))
                q[s].append(out.q[:, -1].float().cpu().numpy())
                if out.attention is None:
                    att[s] = None
                elif att[s] is not None:
                    att[s].append(out.attention.float().cpu().numpy())
        q_np = {s: np.concatenate(v).astype(np.float32) for s, v in q.items()}
        att_np = {s: (None if v is None else np.concatenate(v).astype(np.float32)) for s, v in att.items()}
        q_t = {s: torch.from_numpy(v) for s, v in q_np.items()}
        weights = None if self.stream_weights is None else tuple(self.stream_weights.get(m, 0.0) for m in MODALITIES)
        fused = fuse(q_t.get("gray"), q_t.get("depth"), self.fusion, weights).numpy().astype(np.float32)
        return fused, q_np, att_np

    def act(self, obs: dict[str, np.ndarray], epsilon: float, rng: np.random.Generator,
            depth_max_mm: int = DEFAULT_DEPTH_MAX_MM, cycle_step: int | None = None) -> Decision:
        """Epsilon-greedy on the fused step-8 Q-values of one observation (uint8 gray / uint16 depth
        [8, 240, 320]), centre crop. The networks run whatever epsilon is, so Q and attention are logged.
        `cycle_step`: explore with action `cycle_step mod 4` instead of a uniform draw (`epsilon_greedy`)."""
        fused, q, att = self.q_values({s: obs[s][None] for s in self.streams if s in obs}, depth_max_mm)
        action, greedy = epsilon_greedy(fused[0], epsilon, rng, cycle_step)
        return Decision(action=action, greedy=greedy, q_fused=fused[0], q={s: v[0] for s, v in q.items()},
                        attention={s: (None if v is None else v[0]) for s, v in att.items()})

    # --- learning ------------------------------------------------------------------------------------

    def update(self, batches: dict[str, dict[str, torch.Tensor]]) -> dict[str, dict[str, float]]:
        """One minibatch update per stream (the same sampled experiences, each stream its own modality)."""
        if set(batches) != set(self.streams):
            raise ValueError(f"update: batches for {sorted(batches)}, agent streams {list(self.streams)}")
        return {s: self.learners[s].update(batches[s]) for s in self.streams}

    @property
    def gamma(self) -> float:
        return float(self.config["gamma"])

    def target_max_q(self, stream: str, s_next: torch.Tensor) -> torch.Tensor:
        """max_a' Q_target,t(s', a') [B, T] of one stream (see StreamLearner.target_max_q)."""
        return self.learners[stream].target_max_q(s_next)

    def close_day(self) -> None:
        """The end of a learn day (the learn stage calls it after the day's updates): under `agent.average_days`
        every stream then acts with the mean of its last k day-end networks (`StreamLearner.close_day`)."""
        for learner in self.learners.values():
            learner.close_day()

    def set_lr_scale(self, scale: float) -> None:
        """Run every stream's next updates at `learn.lr` times `scale` (`agent.day.lr_scale`)."""
        for learner in self.learners.values():
            learner.lr_scale = float(scale)

    def sync_target(self) -> None:
        """Copy online -> target in every stream (the update_target stage, once per day; with
        `learn.target_sync_every` also within the day, `LearningDay`)."""
        for learner in self.learners.values():
            learner.sync_target()

    # --- state -------------------------------------------------------------------------------------

    def state(self) -> dict[str, torch.Tensor]:
        """Everything a bit-exact resume needs (online, target, optimizer buffers, update counters) as one
        flat {"<stream>.<key>": CPU tensor} dict (keys: `StreamLearner.state`): the campaign's state files
        and the learn stage's checkpoints hold exactly this, plus `STREAM_WEIGHTS_KEY` once the stream weights
        are set. A snapshot: later updates do not alter it."""
        out = {f"{s}.{k}": v for s, l in self.learners.items() for k, v in l.state().items()}
        if self.stream_weights is not None:
            out[STREAM_WEIGHTS_KEY] = torch.tensor([self.stream_weights.get(m, 0.0) for m in MODALITIES],
                                                   dtype=torch.float64)
        return out

    def set_stream_weights(self, weights: dict[str, float] | None) -> None:
        """The fusion's weight of each stream (`agent.reliability`; each >= 0), or None for 1/2 each. Only for
        an agent built with fusion_weights="handshake_auc"."""
        if weights is not None and self.fusion_weights == "equal":
            raise ValueError("stream weights: this agent fuses its streams 1/2 each (fusion_weights='equal')")
        if weights is not None:
            if set(weights) != set(self.streams) or any(not (w >= 0) for w in weights.values()):
                raise ValueError(f"stream weights {weights}: expected one weight >= 0 per stream {list(self.streams)}")
            weights = {s: float(weights[s]) for s in self.streams}
        self.stream_weights = weights

    def load_state(self, tensors: dict[str, torch.Tensor]) -> None:
        """Restore `state()`; ValueError when the streams or keys do not match this agent."""
        tensors = dict(tensors)
        weights = tensors.pop(STREAM_WEIGHTS_KEY, None)
        found = {k.split(".", 1)[0] for k in tensors}
        if found != set(self.streams):
            raise ValueError(f"agent state for streams {sorted(found)}, agent has {list(self.streams)}")
        for s, learner in self.learners.items():
            learner.load_state({k[len(s) + 1:]: v for k, v in tensors.items() if k.startswith(f"{s}.")})
        if weights is None or self.fusion_weights == "equal":  # e.g. a campaign forked back to the paper's fusion
            self.stream_weights = None
        else:
            w = weights.double().tolist()
            if len(w) != len(MODALITIES):
                raise ValueError(f"{STREAM_WEIGHTS_KEY}: expected {len(MODALITIES)} weights, got {len(w)}")
            self.set_stream_weights({s: w[MODALITIES.index(s)] for s in self.streams})

    def _metadata(self, stream: str, which: str) -> dict[str, str]:
        c = self.config
        meta = {"format": WEIGHTS_FORMAT, "stream": stream, "which": which, "model": c["model"],
                "attention": str(c["attention"]), "q_head_relu": str(c["q_head_relu"])}
        if c.get("feature_norm"):
            meta["feature_norm"] = "True"
        if c.get("input_norm"):
            meta["input_norm"] = "True"
        if c.get("downsample"):
            meta["downsample"] = str(c["downsample"])
        if c.get("dueling"):
            meta["dueling"] = "True"
        return meta

    def weights_path(self, path_prefix: str | Path, stream: str) -> Path:
        """f"{path_prefix}_{stream}.safetensors"."""
        return Path(f"{path_prefix}_{stream}.safetensors")

    def save_weights(self, path_prefix: str | Path, which: str = "online") -> list[Path]:
        """Write each stream's online (or target, or under `agent.weight_average` its averaged) weights to its own
        safetensors file; return the paths."""
        paths = []
        for s, learner in self.learners.items():
            net = self._net(learner, which)
            tensors = {k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()}
            path = self.weights_path(path_prefix, s)
            # one metadata key holding canonical JSON: safetensors keeps metadata in a hash map whose order
            # differs between processes, and the file must be byte-identical across runs (exact resume)
            save_file(tensors, str(path), metadata={"mdarqn": json.dumps(self._metadata(s, which), sort_keys=True)})
            paths.append(path)
        return paths

    def load_weights(self, path_prefix: str | Path, which: str = "online") -> None:
        """Read the files `save_weights` wrote into the online (or target) networks; ValueError on a
        missing file, another model's weights or mismatched tensors."""
        from safetensors import safe_open

        for s, learner in self.learners.items():
            path = self.weights_path(path_prefix, s)
            if not path.is_file():
                raise ValueError(f"{path}: no such weights file")
            try:
                with safe_open(str(path), framework="pt") as f:
                    meta = json.loads((f.metadata() or {}).get("mdarqn", "{}"))
                tensors = load_file(str(path))
            except Exception as e:  # safetensors raises its own error types for corrupt headers
                raise ValueError(f"{path}: not a readable safetensors file ({e})") from e
            want = self._metadata(s, which)
            for key in ("model", "attention", "q_head_relu", "stream", "feature_norm", "input_norm",
                        "downsample", "dueling"):
                if meta.get(key) != want.get(key):
                    raise ValueError(f"{path}: {key}={meta.get(key)!r}, this agent expects {want.get(key)!r}")
            try:
                self._net(learner, which).load_state_dict(tensors)
            except RuntimeError as e:
                raise ValueError(f"{path}: weights do not fit the network ({str(e).splitlines()[0]})") from e

    @staticmethod
    def _net(learner: StreamLearner, which: str) -> torch.nn.Module:
        if which == "online":
            return learner.online
        if which == "target":
            return learner.target
        if which == "average" and learner.average is not None:
            return learner.average
        raise ValueError("which must be 'online', 'target' or (under agent.weight_average or agent.average_days) "
                         f"'average', got {which!r}")
