"""The probe's defaults and `--issue-probe` (issue 10 item 5; README "The probe's defaults")."""

import json
import os
import subprocess
import sys

import pytest

from mdarqn_cli.evaluation.probe import probe_options

# What the README and `env probe --help` promise, written out by hand.
DEFAULTS = {"train_steps": 9600, "epochs": 6, "target": "acceptable", "input_norm": True, "downsample": 3}
ISSUE = {"train_steps": 2400, "epochs": 6, "target": "best", "input_norm": False, "downsample": 1}


def test_a_probe_takes_what_it_is_given_then_the_preset_then_the_defaults():
    assert probe_options() == DEFAULTS
    assert probe_options(issue_probe=True) == ISSUE
    # MDQN keeps the authors' full-resolution layers unless asked otherwise
    assert probe_options("mdqn") == {**DEFAULTS, "downsample": 1}
    # a given option wins over either; a given False or 1 is not "not given"
    assert probe_options(issue_probe=True, target="acceptable", epochs=2) == {**ISSUE, "target": "acceptable",
                                                                            "epochs": 2}
    assert probe_options(input_norm=False, downsample=1) == {**DEFAULTS, "input_norm": False, "downsample": 1}
    assert probe_options(train_steps=None) == DEFAULTS
    with pytest.raises(TypeError, match="shift"):
        probe_options(shift=3)


def _probe(tmp_path, *args):
    r = subprocess.run([sys.executable, "-m", "mdarqn_cli", "env", "probe", "--steps", "32", "--test-steps", "2",
                        "--epochs", "1", "--quiet", *args], cwd=tmp_path, capture_output=True, text=True,
                       timeout=300, env={**os.environ, "MUJOCO_GL": "egl"})
    assert r.returncode == 0, r.stderr[-2000:]
    (report,) = [json.loads(x) for x in r.stdout.splitlines() if x.startswith("{")]
    return report


@pytest.mark.skipif(os.environ.get("MDARQN_SLOW") != "1",
                    reason="runs `env probe` twice end to end (about 45 s on 2 cores; in the slow tier since "
                           "2026-12-25, when the default tier neared its 10 minutes); set MDARQN_SLOW=1 (CI runs it)")
def test_env_probe_runs_its_defaults_and_the_issue_s_probe_as_a_user_runs_them(tmp_path):
    picked = ("target", "input_norm", "downsample")
    default = _probe(tmp_path)
    assert {k: default[k] for k in picked} == {k: DEFAULTS[k] for k in picked}
    issue = _probe(tmp_path, "--issue-probe")
    assert {k: issue[k] for k in picked} == {k: ISSUE[k] for k in picked}
    both = _probe(tmp_path, "--issue-probe", "--input-norm", "--downsample", "2", "--hand-weight", "2.5")
    assert {k: both[k] for k in picked} == {"target": "best", "input_norm": True, "downsample": 2}
    assert both["hand_weight"] == 2.5 and default["hand_weight"] == issue["hand_weight"] == 1.0
    # 32 steps are two worlds of 25: the explicit --steps wins over either preset's
    assert default["train_steps"] == issue["train_steps"] == 50


def test_env_probe_help_names_the_defaults_and_the_issue_s_probe(tmp_path):
    r = subprocess.run([sys.executable, "-m", "mdarqn_cli", "env", "probe", "--help"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=60, env={**os.environ, "COLUMNS": "200"})
    assert r.returncode == 0
    text = " ".join(r.stdout.split())  # the help wraps its columns
    for words in ("--issue-probe", "--no-input-norm", "[default: (9600)]", "[default: (acceptable)]",
                  "[default: (3 for MDARQN, 1 for MDQN)]", "[default: (6)]", "[default: (--input-norm)]"):
        assert words in text, words
