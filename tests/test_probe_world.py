"""`env probe --config / --set`: the probe learns the labels of a world variant, and its report names it (issue 10:
"the tool a researcher runs before a 14-day campaign to learn whether a world is learnable")."""

from __future__ import annotations

import json

import numpy as np
from cli import mdarqn

from mdarqn_cli.config_sim import SimConfig
from mdarqn_cli.evaluation.probe import gather


def test_a_world_variant_names_only_the_keys_that_differ_from_the_built_in_world():
    assert SimConfig().deviations() == {}
    assert SimConfig.from_dict({"dressed_alike": False}).deviations() == {}  # the default, spelled out
    variant = SimConfig.from_dict({"dressed_alike": True, "max_people": 3, "arrival_mix": [0.25, 0.25, 0.25, 0.25]})
    assert variant.deviations() == {"dressed_alike": True, "max_people": 3, "arrival_mix": [0.25, 0.25, 0.25, 0.25]}


def test_the_probe_gathers_the_variant_s_frames():
    """Dressed alike, the same seeds and behaviour give the same labels and depth frames, and other grey frames
    (the variant reaches the renderer of the probe's spawned workers, not only its report)."""
    own = gather([700_003], 3, workers=1)
    alike = gather([700_003], 3, sim={"dressed_alike": True}, workers=1)
    assert np.array_equal(own.best, alike.best) and own.acceptable == alike.acceptable
    assert np.array_equal(own.action, alike.action)
    assert np.array_equal(own.frames["depth"], alike.frames["depth"])
    assert not np.array_equal(own.frames["gray"], alike.frames["gray"])


def test_env_probe_set_probes_a_variant_and_says_so_and_refuses_bad_keys(tmp_path):
    """As a user runs it (a subprocess; the entry point maps a user mistake to one line and exit code 2)."""
    small = ("env", "probe", "--steps", "32", "--test-steps", "2", "--epochs", "1")
    r = mdarqn(*small, "--set", "env.sim.dressed_alike=true", "--quiet")
    (line,) = [json.loads(x) for x in r.stdout.splitlines() if x.startswith("{")]
    assert line["world"] == {"dressed_alike": True} and 0.0 <= line["accuracy"] <= 1.0
    text = mdarqn(*small)  # the table form names the world it probed
    assert text.stdout.rstrip().splitlines()[-1] == "world: the built-in world"
    (fit,) = [x for x in text.stdout.splitlines() if x.startswith("on ") and "of its own training steps" in x]
    assert fit.startswith("on 50 of its own training steps: accuracy ")  # 32 asked, 2 scenes of 25 gathered
    (goal,) = [x for x in text.stdout.splitlines() if x.startswith("targets (0.85 / 0.8 / 0.05, +0.25 over")]
    assert goal.endswith(": met") or ": missed: " in goal
    rules = [x for x in text.stdout.splitlines() if x.startswith("  ") and " steps  accuracy " in x]
    assert len(rules) == 6 and all(" on training steps " in x for x in rules)
    n_fit = sum(int(x.rsplit("(", 1)[1].rstrip(")")) for x in rules)
    assert n_fit == 50  # every scored training step is decided by exactly one rule
    for bad in (["--set", "env.sim.no_such_key=1"], ["--set", "env.sim.dressed_alike=maybe"],
                ["--config", str(tmp_path / "missing.yaml")]):
        b = mdarqn(*small, *bad, check=False)
        assert b.returncode == 2 and "Traceback" not in b.stderr, (bad, b.stderr)
        assert len(b.stderr.strip().splitlines()) == 1, b.stderr
