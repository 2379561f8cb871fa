"""The config schema: YAML, overrides, ablation flags, and one clear line per mistake."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from mdarqn_cli.config import PAPER_STEPS_PER_DAY, Ablation, ConfigError, from_dict, resolve

ROOT = Path(__file__).resolve().parents[1]
EXP = ROOT / "experiments"


def test_paper_yaml_is_the_paper_protocol():
    cfg = resolve(EXP / "paper.yaml")
    # DESIGN section 4: 10 x 2000 / 25 = 800 updates per stream per day, memory 3750, gamma 0.99.
    assert cfg.learn.passes * cfg.learn.mini_buffer // cfg.learn.minibatch == 800
    assert (cfg.learn.replay_capacity, cfg.learn.gamma, cfg.learn.lr) == (3750, 0.99, 0.00025)
    assert (cfg.policy.epsilon_start, cfg.policy.epsilon_end, cfg.policy.anneal_steps) == (1.0, 0.1, 28000)
    # the real robot's days (FACTS.md): 13,931 steps in all
    assert sum(cfg.steps_on(d) for d in range(1, 15)) == 13931 == sum(PAPER_STEPS_PER_DAY)
    assert cfg.steps_before(3) == 2009 + 2009


def test_every_shipped_config_is_valid():
    files = sorted(EXP.glob("*.yaml")) + sorted((EXP / "ablations").glob("*.yaml"))
    assert len(files) >= 10
    for f in files:
        resolve(f)


def test_penalty_ablations_cover_fig5():
    got = sorted(resolve(f).reward.failure_penalty for f in (EXP / "ablations").glob("penalty_*.yaml"))
    assert got == [0.0, 0.1, 0.2, 0.5, 1.0]


def test_overrides_and_flags_apply_in_order():
    cfg = resolve(EXP / "smoke.yaml", ["learn.lr=0.001", "agent.streams=depth", "reward.failure_penalty=0.3"],
                  Ablation(augment=False, attention=False, model="mdqn", penalty=0.5, seed=7))
    assert cfg.learn.lr == 0.001 and cfg.agent.streams == ["depth"]
    assert cfg.reward.failure_penalty == 0.5  # the flag wins over --set
    assert (cfg.augment.enabled, cfg.agent.attention, cfg.agent.model, cfg.seed) == (False, False, "mdqn", 7)


def test_every_problem_is_one_line_naming_the_key():
    with pytest.raises(ConfigError) as e:
        from_dict({"lern": {}, "agent": {"modle": "x", "model": "foo"}, "seed": "x", "learn": {"gamma": 1.5}})
    problems = e.value.problems
    assert "lern: unknown key (did you mean 'learn'?)" in problems
    assert "agent.modle: unknown key (did you mean 'agent.model'?)" in problems
    assert any(p.startswith("agent.model: expected 'mdarqn' | 'mdqn'") for p in problems)
    assert "seed: expected an integer, got 'x'" in problems


def test_value_checks():
    for bad, key in [({"learn": {"gamma": 1.0}}, "learn.gamma"), ({"agent": {"streams": ["rgb"]}}, "agent.streams"),
                     ({"collect": {"steps_per_day": [5, 5]}}, "collect.steps_per_day"),
                     ({"env": {"kind": "recorded"}}, "env.logs"),
                     ({"steering": {"x_thresholds": [10, 5, 100, 150]}}, "steering.x_thresholds")]:
        with pytest.raises(ConfigError) as e:
            from_dict(bad)
        assert e.value.problems[0].startswith(key), e.value.problems


def test_cli_bad_config_exits_2_and_writes_nothing(tmp_path):
    target = tmp_path / "c"
    r = subprocess.run([sys.executable, "-m", "mdarqn_cli", "campaign", "new", str(target), "--set", "learn.lr=abc",
                        "--set", "agnt.model=mdqn"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2
    assert r.stderr.splitlines() == ["error: learn.lr: expected a number, got 'abc'",
                                     "error: agnt: unknown key (did you mean 'agent'?)"]
    assert "Traceback" not in r.stderr and not target.exists()


def test_cli_missing_config_file(tmp_path):
    r = subprocess.run([sys.executable, "-m", "mdarqn_cli", "campaign", "new", str(tmp_path / "c"), "--config",
                        str(tmp_path / "nope.yaml")], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "no such config file" in r.stderr and "Traceback" not in r.stderr
