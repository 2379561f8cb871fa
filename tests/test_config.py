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


def test_config_owns_the_sim_schema_without_importing_envs():
    """config sits at the bottom of the layering: building a config loads nothing of envs/ (nor torch)."""
    code = ("import sys; from mdarqn_cli.config import from_dict; from_dict({'env': {'sim': {'max_people': 2}}}); "
            "print(sorted(m for m in sys.modules if m.startswith('mdarqn_cli.envs') or m == 'torch'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": str(ROOT)}).stdout
    assert out.strip() == "[]"
    from mdarqn_cli.config_sim import SimConfig
    from mdarqn_cli.envs.sim import SimConfig as Reexported

    assert Reexported is SimConfig
    with pytest.raises(ConfigError, match="env.sim: sim: unknown key 'max_peple'"):
        from_dict({"env": {"sim": {"max_peple": 2}}})


def test_stimulus_steering_turns_by_the_configured_field_of_view():
    import math

    from mdarqn_cli.config_sim import SimConfig
    from mdarqn_cli.protocol.stages.common import sim_config, stimulus_turn

    assert SimConfig().fov_deg == (57.0, 44.0)  # DESIGN section 5: about 57 x 44 degrees
    assert sim_config(from_dict({})).fov_deg == (57.0, 44.0)
    # the frame's right edge and top edge are half a field of view away (yaw > 0 turns left, pitch > 0 looks up)
    yaw, pitch = stimulus_turn({"movement": [320, 0]}, (57.0, 44.0))
    assert math.isclose(yaw, -math.radians(28.5)) and math.isclose(pitch, math.radians(22.0))
    wide = sim_config(from_dict({"env": {"sim": {"fovy_deg": 60.0}}}))
    assert wide.fov_deg == (75.0, 60.0)  # 2 atan(tan(30 deg) * 4/3) = 75.2 degrees across the 4:3 frame
    assert stimulus_turn({"sound": {"direction": 0.3}}, wide.fov_deg) == (0.3, 0.0)
    assert stimulus_turn(None, wide.fov_deg) == (0.0, 0.0)


def test_no_private_name_is_imported_across_modules():
    """A leading underscore means "this module's own": nothing imports one from another module."""
    import ast

    found = []
    for path in sorted([*(ROOT / "mdarqn_cli").rglob("*.py"), *(ROOT / "tests").glob("*.py")]):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("mdarqn_cli"):
                found += [f"{path.relative_to(ROOT)}: {a.name}" for a in node.names
                          if a.name.startswith("_") and not a.name.startswith("__")]
    assert found == []
