"""Sweeps (DESIGN.md section 7): spec expansion and naming, and a real local sweep end to end.

The end-to-end test runs the members from a frozen copy of the package: a campaign refuses to resume
under changed code (its code fingerprint), and the tree may be edited while the test runs.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from mdarqn_cli.config import ConfigError
from mdarqn_cli.sweep import load_spec, member_rows
from mdarqn_cli.sweep.spec import name_part, safe_name

ROOT = Path(__file__).resolve().parents[1]
SWEEPS = ROOT / "experiments" / "sweeps"
SMOKE = SWEEPS / "smoke.yaml"


def write_spec(tmp_path: Path, body: dict) -> Path:
    p = tmp_path / "spec.yaml"
    p.write_text(yaml.safe_dump({"base": str(ROOT / "experiments" / "smoke.yaml"), **body}, sort_keys=False))
    return p


def frozen_package(tmp_path: Path) -> Path:
    snap = tmp_path / "pkg"
    shutil.copytree(ROOT / "mdarqn_cli", snap / "mdarqn_cli", ignore=shutil.ignore_patterns("__pycache__"))
    return snap


def cli(args: list[str], snap: Path, cwd: Path, **env: str) -> subprocess.CompletedProcess:
    full_env = {**os.environ, "PYTHONPATH": str(snap), **env}
    return subprocess.run([sys.executable, "-m", "mdarqn_cli", *args], cwd=cwd, env=full_env,
                          capture_output=True, text=True, timeout=600)


# ------------------------------------------------------------------------------------------ the spec

def test_table1_is_three_rows_times_three_seeds(tmp_path):
    spec = load_spec(SWEEPS / "table1.yaml", out=tmp_path)
    names = [m.name for m in spec.members]
    assert names == ["mdarqn-aug_s0", "mdarqn-aug_s1", "mdarqn-aug_s2", "mdarqn_s0", "mdarqn_s1", "mdarqn_s2",
                     "mdqn_s0", "mdqn_s1", "mdqn_s2"]
    by = {m.name: m for m in spec.members}
    assert [by[n].config.seed for n in ("mdqn_s0", "mdqn_s1", "mdqn_s2")] == [0, 1, 2]
    assert by["mdarqn-aug_s1"].config.augment.enabled and by["mdarqn-aug_s1"].config.agent.model == "mdarqn"
    assert not by["mdarqn_s2"].config.augment.enabled and by["mdarqn_s2"].config.agent.model == "mdarqn"
    assert by["mdqn_s0"].config.agent.model == "mdqn"
    assert {m.group for m in spec.members} == {"mdarqn-aug", "mdarqn", "mdqn"}
    assert all(m.config.days == 14 for m in spec.members)  # the paper's protocol, untouched
    assert spec.out == tmp_path.resolve() and spec.name == "table1"


def test_table1_quick_is_the_three_rows_on_two_seeds_at_a_reduced_scale(tmp_path):
    spec = load_spec("table1-quick", out=tmp_path)  # by name, as `mdarqn sweep run table1-quick`
    assert [m.name for m in spec.members] == ["mdarqn-aug_s0", "mdarqn-aug_s1", "mdarqn_s0", "mdarqn_s1",
                                              "mdqn_s0", "mdqn_s1"]
    by = {m.name: m.config for m in spec.members}
    assert by["mdarqn-aug_s1"].augment.enabled and not by["mdarqn_s0"].augment.enabled
    assert by["mdqn_s1"].agent.model == "mdqn" and by["mdarqn_s1"].agent.model == "mdarqn"
    for c in by.values():  # learncheck's agent (paper-sim), shortened: 3 days of 400 steps, 400 updates a day
        assert c.days == 3 and c.steps_on(1) == 400 and c.reward.failure_penalty == 1.0
        assert c.learn.passes * c.learn.mini_buffer // c.learn.minibatch == 400


def test_a_member_frozen_from_precision_auto_still_matches_its_spec(tmp_path):
    """`campaign new` freezes `precision: auto` as bf16 or fp32; rerunning the sweep must resume that member,
    not refuse it as a changed spec (found running table1-quick, whose base says auto). Other differences,
    an explicit precision among them, are still refused."""
    from mdarqn_cli.sweep.member import spec_difference

    spec = load_spec("table1-quick", out=tmp_path).member("mdarqn-aug_s0").config.to_dict()
    assert spec["precision"] == "auto"
    for resolved in ("bf16", "fp32"):
        assert spec_difference({**spec, "precision": resolved}, spec) == []
    assert spec_difference({**spec, "precision": "bf16"}, {**spec, "precision": "fp32"}) != []
    assert "seed: 1 -> 0" in "; ".join(spec_difference({**spec, "precision": "bf16", "seed": 1}, spec))


def test_penalty_grid_sweeps_the_failure_penalty_of_fig5(tmp_path):
    spec = load_spec(SWEEPS / "penalty.yaml", out=tmp_path)
    assert [m.name for m in spec.members] == ["p0", "p0.1", "p0.2", "p0.5", "p1"]
    assert [m.config.reward.failure_penalty for m in spec.members] == [0.0, 0.1, 0.2, 0.5, 1.0]


def test_grid_is_the_cartesian_product_in_written_order(tmp_path):
    spec = load_spec(write_spec(tmp_path, {"grid": {"model": ["mdarqn", "mdqn"], "attention": [True, False],
                                                     "seed": [3, 4]}}))
    assert [m.name for m in spec.members] == [
        "mdarqn_att_s3", "mdarqn_att_s4", "mdarqn_noatt_s3", "mdarqn_noatt_s4",
        "mdqn_att_s3", "mdqn_att_s4", "mdqn_noatt_s3", "mdqn_noatt_s4"]
    m = spec.member("mdqn_noatt_s4")
    assert (m.config.agent.model, m.config.agent.attention, m.config.seed) == ("mdqn", False, 4)
    assert m.group == "mdqn_noatt"
    assert spec.out == (Path("runs") / "spec").resolve()  # default: runs/<sweep name>, name from the file


def test_members_crossed_with_grid_and_named_from_their_overrides(tmp_path):
    spec = load_spec(write_spec(tmp_path, {
        "name": "mine", "set": {"days": 2, "learn.lr": 0.001},
        "members": [{"model": "mdqn", "augment": False}, {"name": "wide", "streams": ["gray", "depth"]}],
        "grid": {"reward.failure_penalty": [0.5]}}))
    assert [m.name for m in spec.members] == ["mdqn-noaug_p0.5", "wide_p0.5"]
    assert all(m.config.days == 2 and m.config.learn.lr == 0.001 for m in spec.members)
    assert spec.members[0].overrides == {"agent.model": "mdqn", "augment.enabled": False,
                                         "reward.failure_penalty": 0.5}
    assert spec.members[0].labels == {"model": "mdqn", "augment": False, "penalty": 0.5}


def test_name_parts_are_short_and_filesystem_safe():
    assert name_part("learn.lr", 0.0001) == "lr0.0001"
    assert name_part("device", "cuda:0") == "cuda0"
    assert name_part("agent.streams", ["gray", "depth"]) == "gray+depth"
    assert name_part("agent.q_head_relu", False) == "noq-head-relu"  # "_" only separates grid values
    assert name_part("reward.failure_penalty", 1) == "p1"
    assert safe_name("../a b/c") == "a-b-c"
    assert safe_name("///") == "member"


def test_gpu_share_follows_the_device(tmp_path):
    spec = load_spec(write_spec(tmp_path, {"members": [{"name": "c", "device": "cpu"},
                                                       {"name": "g", "device": "cuda"}]}))
    assert [spec.gpus_for(m) for m in spec.members] == [0.0, 0.25]
    spec = load_spec(write_spec(tmp_path, {"members": [{"name": "g", "device": "cuda"}],
                                           "resources": {"cpus": 2, "gpus": 0.5}}))
    assert spec.gpus_for(spec.members[0]) == 0.5 and spec.cpus == 2.0


@pytest.mark.parametrize("body, expect", [
    ({"grids": {"seed": [0]}}, "grids: unknown key (did you mean 'grid'?)"),
    ({"grid": {"penalty": [-1]}}, "member p-1: reward.failure_penalty: expected >= 0"),
    ({"members": [{"name": "x", "learn.lrr": 1}]}, "member x: learn.lrr: unknown key (did you mean 'learn.lr'?)"),
    ({"members": [{"name": "a"}, {"name": "a"}]}, "members share a name (a)"),
    ({"grid": {"seed": []}}, "grid.seed: expected a non-empty list"),
    ({"retries": -1, "grid": {"seed": [0]}}, "retries: expected an integer >= 0"),
    ({}, "a sweep needs a grid, a members list, or both"),
])
def test_spec_mistakes_are_named(tmp_path, body, expect):
    with pytest.raises(ConfigError) as e:
        load_spec(write_spec(tmp_path, body))
    assert any(expect in p for p in e.value.problems), e.value.problems


@pytest.mark.parametrize("body, expect", [
    ({"retries": "two", "grid": {"seed": [0]}}, "retries: expected an integer, got 'two'"),
    ({"resources": {"cpus": 0}, "grid": {"seed": [0]}}, "resources: expected cpus > 0 and gpus >= 0"),
    ({"resources": {"gpu": 1}, "grid": {"seed": [0]}}, "resources.gpu: unknown key (did you mean 'resources.gpus'?)"),
    ({"grid": [0, 1]}, "grid: expected a mapping, got [0, 1]"),
    ({"members": []}, "members: expected a non-empty list of mappings"),
    ({"members": ["mdqn"]}, "members[0]: expected a mapping, got 'mdqn'"),
])
def test_spec_file_is_built_by_the_typed_builder(tmp_path, body, expect):
    """Each problem of the file itself is one line naming the file and the key, as config's builder words it."""
    with pytest.raises(ConfigError) as e:
        load_spec(write_spec(tmp_path, body))
    path = tmp_path / "spec.yaml"
    assert any(p.startswith(f"{path}: {expect}") for p in e.value.problems), e.value.problems


def test_spec_keys_left_empty_take_their_defaults(tmp_path):
    p = tmp_path / "spec.yaml"
    p.write_text(f"base: {ROOT / 'experiments' / 'smoke.yaml'}\nset:\nresources:\nretries:\ngrid: {{seed: [4]}}\n")
    spec = load_spec(p)
    assert [m.name for m in spec.members] == ["s4"] and spec.retries == 2 and (spec.cpus, spec.gpus) == (1.0, None)


def test_a_bad_spec_key_is_one_line_and_exit_2(tmp_path, capsys):
    from mdarqn_cli.cli.main import main

    spec = write_spec(tmp_path, {"grid": {"seed": [0]}, "retrys": 1})
    with pytest.raises(SystemExit) as e:
        main(["sweep", "status", str(spec)])
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and err == [f"error: {spec}: retrys: unknown key (did you mean 'retries'?)"]


def test_cli_user_error_is_one_line_and_exit_2(tmp_path, capsys):
    from mdarqn_cli.cli.main import main

    for argv in (["sweep", "status", str(tmp_path / "nope.yaml")], ["sweep", str(tmp_path / "nope.yaml")]):
        with pytest.raises(SystemExit) as e:
            main(argv)
        err = capsys.readouterr().err.strip().splitlines()
        assert e.value.code == 2 and err == [f"error: {tmp_path / 'nope.yaml'}: no such sweep spec"]


# ------------------------------------------------------------------------------------ a real local sweep

def test_local_sweep_retries_a_killed_member_and_reports_a_failed_one(tmp_path):
    snap, out = frozen_package(tmp_path), tmp_path / "out"
    # A campaign frozen with another seed where member `mdarqn` would go: a final failure, not retried.
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump({**load_spec(SMOKE).member("mdarqn").config.to_dict(), "seed": 7}))
    made = cli(["campaign", "new", str(out / "mdarqn"), "--config", str(other)], snap, tmp_path)
    assert made.returncode == 0, made.stderr
    # Member `mdarqn-aug` SIGKILLs its own worker at its 3rd collect step, in its first attempt only.
    r = cli(["sweep", str(SMOKE), "--out", str(out), "--workers", "2"], snap, tmp_path,
            MDARQN_SWEEP_TEST_KILL="mdarqn-aug:3")
    assert r.returncode == 1, r.stdout + r.stderr
    assert "mdarqn-aug: failed (attempt 1): worker process died (killed by signal 9)" in r.stdout
    assert "mdarqn-aug: done (attempt 2)" in r.stdout
    assert "1 done, 1 failed" in r.stdout

    aug = out / "mdarqn-aug"
    for stage in ("collect", "augment", "learn", "update_target", "evaluate"):
        assert (aug / "day_01" / stage / "DONE.json").is_file()
    assert json.loads((aug / "day_01" / "collect" / "summary.json").read_text())["steps"] == 4
    ev = [json.loads(line) for line in (aug / "events.jsonl").read_text().splitlines()]
    starts = [e for e in ev if e["event"] == "stage_started" and e["stage"] == "collect"]
    assert len(starts) == 2  # killed inside collect, then resumed by the retry
    sweep_ev = [json.loads(line) for line in (out / "sweep_events.jsonl").read_text().splitlines()]
    pids = [e["pid"] for e in sweep_ev if e["event"] == "member_attempt" and e["member"] == "mdarqn-aug"]
    assert len(pids) == 2 and pids[0] != pids[1]

    resolved = yaml.safe_load((out / "sweep.yaml").read_text())
    assert [m["name"] for m in resolved["members"]] == ["mdarqn-aug", "mdarqn"]
    assert resolved["members"][1]["overrides"] == {"agent.model": "mdarqn", "augment.enabled": False}

    rows = {r["name"]: r for r in member_rows(load_spec(SMOKE, out))}
    assert rows["mdarqn-aug"]["state"] == "done" and rows["mdarqn-aug"]["cells"] == ["done"]
    assert rows["mdarqn"]["state"] == "failed" and "frozen with another config" in rows["mdarqn"]["error"]
    assert "seed: 7 -> 0" in rows["mdarqn"]["error"]

    st = cli(["sweep", "status", str(SMOKE), "--out", str(out)], snap, tmp_path)
    assert st.returncode == 0 and "mdarqn-aug" in st.stdout and "1/1" in st.stdout and "0/1" in st.stdout

    # A sweep resumes by resuming its members: a done member is opened and left as it is.
    n_events = len((aug / "events.jsonl").read_text().splitlines())
    again = cli(["sweep", "run", str(SMOKE), "--out", str(out), "--member", "mdarqn-aug"], snap, tmp_path)
    assert again.returncode == 0 and "1 done, 0 failed" in again.stdout, again.stdout + again.stderr
    assert len((aug / "events.jsonl").read_text().splitlines()) == n_events
