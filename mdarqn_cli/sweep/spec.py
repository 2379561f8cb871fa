"""Sweep specs: a base config and a grid and/or list of overrides, expanded into named members.

A sweep (DESIGN.md section 7) is how the paper's Table I (MDARQN with augmentation, MDARQN, MDQN over
seeds) and Fig. 5 (accuracy against the failure penalty of section V-C) are produced: every member is an
ordinary campaign, so the spec only has to say which overrides make each member.

    name: table1                 # default: the spec file's stem; output in runs/<name>/
    base: ../paper.yaml          # the base config, relative to the spec file
    set: {days: 14}              # overrides every member gets (not part of member names)
    members:                     # a list; each a mapping of overrides and an optional name
      - {name: mdarqn-aug, model: mdarqn, augment: true}
      - {model: mdqn, augment: false}          # named from its overrides: mdqn-noaug
    grid:                        # cartesian product, crossed with every member (or alone)
      seed: [0, 1, 2]
    retries: 2                   # attempts after the first for a member that fails
    resources: {cpus: 1, gpus: null}   # per member (Ray); gpus null: 0 on cpu, 0.25 on cuda

Override keys are the ablation names of `mdarqn campaign new` (model, augment, attention, streams,
penalty, seed, device, precision) or any dotted config key (`reward.failure_penalty`, `learn.lr`).

The file's keys (`SpecFile`) and every member's config are built by config's typed builder, so a mistake
reads as it does in a campaign config: one line per problem, naming the file (or member) and the key.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from mdarqn_cli.config import (
    CampaignConfig,
    ConfigError,
    build,
    find_config,
    from_dict,
    read_mapping,
    read_yaml,
    set_dotted,
)

ALIASES: dict[str, str] = {
    "model": "agent.model",
    "augment": "augment.enabled",
    "attention": "agent.attention",
    "streams": "agent.streams",
    "penalty": "reward.failure_penalty",
    "failure_penalty": "reward.failure_penalty",
    "seed": "seed",
    "device": "device",
    "precision": "precision",
    "days": "days",
}
SHORT: dict[str, str] = {"agent.model": "model", "augment.enabled": "augment", "agent.attention": "attention",
                         "agent.streams": "streams", "reward.failure_penalty": "penalty"}
DEFAULT_RETRIES = 2
CUDA_GPU_SHARE = 0.25  # four tiny members share one accelerator unless the spec says otherwise
_UNSAFE = re.compile(r"[^A-Za-z0-9.+-]+")


@dataclass
class Resources:
    """What one member asks Ray for; gpus None: 0 on cpu, CUDA_GPU_SHARE on cuda."""

    cpus: float = 1.0
    gpus: float | None = None


@dataclass
class SpecFile:
    """The keys of a sweep spec file (the module docstring), as config's typed builder reads them."""

    name: str = ""
    base: str = ""
    description: str = ""
    set: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, Any] = field(default_factory=dict)
    members: list[dict[str, Any]] | None = None
    retries: int = DEFAULT_RETRIES
    resources: Resources = field(default_factory=Resources)


@dataclass
class Member:
    """One campaign of a sweep: its name, its overrides (dotted keys) and its resolved config."""

    name: str
    group: str  # the name without its seed: members of one group differ only by seed (Table I spread)
    overrides: dict[str, Any]
    labels: dict[str, Any]
    config: CampaignConfig

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "group": self.group, "overrides": self.overrides, "labels": self.labels}


@dataclass
class SweepSpec:
    """A parsed, validated sweep spec with its members expanded."""

    name: str
    path: Path
    base: Path
    out: Path
    members: list[Member]
    retries: int = DEFAULT_RETRIES
    cpus: float = 1.0
    gpus: float | None = None
    description: str = ""
    common: dict[str, Any] = field(default_factory=dict)

    def gpus_for(self, member: Member) -> float:
        """The accelerator share one member asks Ray for."""
        if self.gpus is not None:
            return self.gpus
        return CUDA_GPU_SHARE if member.config.device.startswith("cuda") else 0.0

    def member(self, name: str) -> Member:
        for m in self.members:
            if m.name == name:
                return m
        raise ConfigError([f"{self.path}: no member named {name!r} (members: "
                           f"{', '.join(m.name for m in self.members)})"])

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "spec": str(self.path), "base": str(self.base), "out": str(self.out),
                "description": self.description, "set": self.common, "retries": self.retries,
                "resources": {"cpus": self.cpus, "gpus": self.gpus},
                "members": [m.to_dict() for m in self.members]}


def dotted(key: str) -> str:
    """An override key in the config's dotted form (`penalty` -> `reward.failure_penalty`)."""
    return ALIASES.get(key, key)


def name_part(key: str, value: Any) -> str:
    """The piece of a member name one override gives (`augment: false` -> `noaug`, `seed: 2` -> `s2`)."""
    short = SHORT.get(key, key.rsplit(".", 1)[-1])
    if short == "augment":
        text = "aug" if value else "noaug"
    elif short == "attention":
        text = "att" if value else "noatt"
    elif short == "model":
        text = str(value)
    elif short == "streams":
        text = "+".join(value) if isinstance(value, list) else str(value).replace(",", "+")
    elif short == "penalty":
        text = f"p{float(value):g}"
    elif short == "seed":
        text = f"s{value}"
    elif short == "device":
        text = str(value).replace(":", "")
    elif isinstance(value, bool):
        text = short if value else f"no{short}"
    else:
        text = f"{short}{value}"
    return safe_name(text)


def safe_name(text: str) -> str:
    """A filesystem-safe name: letters, digits, '.', '+', '-'; nothing else, no leading dot."""
    return _UNSAFE.sub("-", str(text)).strip("-.") or "member"


def _normalise(overrides: dict[str, Any]) -> dict[str, Any]:
    return {dotted(str(k)): v for k, v in overrides.items()}


def _join(head_name: str | None, head: list[tuple[str, str]], grid: list[tuple[str, str]], *,
          with_seed: bool) -> str:
    """`<member>_<grid value>_...`: a listed member's own overrides joined by '-', grid values by '_'
    (`mdarqn-aug_s0`); without the seed it is the member's group."""
    def keep(parts: list[tuple[str, str]]) -> list[str]:
        return [p for k, p in parts if with_seed or k != "seed"]

    first = head_name or "-".join(keep(head))
    return "_".join(x for x in [first, *keep(grid)] if x) or "base"


def read_spec_file(path: Path) -> SpecFile:
    """The spec file's keys, built by config's typed builder and checked; a ConfigError holds one line per
    problem, each naming the file and the key."""
    problems: list[str] = []
    raw = {k: v for k, v in read_mapping(path).items() if v is not None}  # `key:` left empty: the default
    spec = build(SpecFile, raw, "", problems)
    if not spec.base:
        problems.append("base: a sweep needs a base config (e.g. base: ../paper.yaml)")
    for k, values in spec.grid.items() if isinstance(spec.grid, dict) else ():
        if not isinstance(values, list) or not values:
            problems.append(f"grid.{k}: expected a non-empty list of values, got {values!r}")
    if spec.members is not None and not spec.members:
        problems.append(f"members: expected a non-empty list of mappings, got {spec.members!r}")
    if not problems and not spec.grid and not spec.members:
        problems.append("a sweep needs a grid, a members list, or both")
    if isinstance(spec.retries, int) and spec.retries < 0:
        problems.append(f"retries: expected an integer >= 0, got {spec.retries!r}")
    cpus, gpus = spec.resources.cpus, spec.resources.gpus
    if isinstance(cpus, float) and (cpus <= 0 or (isinstance(gpus, float) and gpus < 0)):
        problems.append(f"resources: expected cpus > 0 and gpus >= 0, got {{cpus: {cpus:g}, gpus: {gpus}}}")
    if problems:
        raise ConfigError([f"{path}: {p}" for p in problems])
    return spec


def load_spec(path: str | Path, out: str | Path | None = None) -> SweepSpec:
    """Read (a path, or a built-in sweep's name: `table1`), expand and validate a spec; every member's config
    is resolved now, so a bad override is reported (one line per problem, naming the member) before any
    campaign starts."""
    path = find_config(path, "sweep")
    raw = read_spec_file(path)
    name = safe_name(raw.name or path.stem)
    base = (path.parent / raw.base).resolve()
    common = _normalise(raw.set)
    axes = [(dotted(str(k)), values) for k, values in raw.grid.items()]
    base_data = read_yaml(base)
    problems: list[str] = []

    heads: list[tuple[str | None, dict[str, Any]]] = []
    for entry in raw.members or [{}]:
        entry = dict(entry)
        given = entry.pop("name", None)
        heads.append((None if given is None else safe_name(given), _normalise(entry)))
    members: list[Member] = []
    for head_name, head in heads:
        for combo in itertools.product(*[[(k, v) for v in vs] for k, vs in axes]):
            overrides = {**head, **dict(combo)}
            head_parts = [(k, name_part(k, v)) for k, v in head.items()]
            grid_parts = [(k, name_part(k, v)) for k, v in combo]
            member_name = _join(head_name, head_parts, grid_parts, with_seed=True)
            group = _join(head_name, head_parts, grid_parts, with_seed=False)
            data = yaml.safe_load(yaml.safe_dump(base_data))  # a deep copy that stays plain YAML
            for k, v in {**common, **overrides}.items():
                set_dotted(data, k, v)
            try:
                cfg = from_dict(data)
            except ConfigError as e:
                problems.extend(f"member {member_name}: {p}" for p in e.problems)
                continue
            labels = {SHORT.get(k, k): v for k, v in overrides.items()}
            members.append(Member(member_name, group, overrides, labels, cfg))
    seen: dict[str, int] = {}
    for m in members:
        seen[m.name] = seen.get(m.name, 0) + 1
    dup = sorted(n for n, c in seen.items() if c > 1)
    if dup:
        problems.append(f"{path}: members share a name ({', '.join(dup)}): give each a distinct `name:`")
    if problems:
        raise ConfigError(problems)
    out_dir = Path(out) if out is not None else Path("runs") / name
    return SweepSpec(name=name, path=path.resolve(), base=base, out=out_dir.resolve(), members=members,
                     retries=raw.retries, cpus=raw.resources.cpus, gpus=raw.resources.gpus,
                     description=raw.description, common=common)
