"""Bad input (issue 12): one line on stderr, exit code 2, nothing written. Real processes throughout;
"nothing written" is the file tree (and the bytes of files already there) before and after."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from cli import ROOT, SMOKE, events, mdarqn

NO_DAC = ("setpriv", "--bounding-set=-dac_override,-dac_read_search", "--")


def tree(root: Path) -> dict[str, str]:
    """Every path under `root` with the sha256 of each file's bytes ('' for directories)."""
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else ""
            for p in sorted(root.rglob("*"))}


def one_line(r: subprocess.CompletedProcess) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    return lines[0]


def test_a_base_cycle_names_the_files(tmp_path):
    (tmp_path / "a.yaml").write_text("base: b.yaml\ndays: 2\n")
    (tmp_path / "b.yaml").write_text("base: a.yaml\n")
    before = tree(tmp_path)
    line = one_line(mdarqn("campaign", "new", str(tmp_path / "run"), "--config", str(tmp_path / "a.yaml"),
                           check=False))
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    assert line == f"error: {b}: base: cycle {a} -> {b} -> {a}"
    assert tree(tmp_path) == before


def test_a_run_path_that_cannot_be_created(tmp_path):
    (tmp_path / "file").write_text("x")
    before = tree(tmp_path)
    line = one_line(mdarqn("campaign", "new", str(tmp_path / "file" / "run"), "--config", str(SMOKE), check=False))
    assert line == f"error: {tmp_path}/file/run: cannot create the run directory ({tmp_path}/file is a file, " \
                   f"not a directory)"
    line = one_line(mdarqn("campaign", "new", str(tmp_path / "file"), "--config", str(SMOKE), check=False))
    assert line == f"error: {tmp_path}/file: exists and is not a directory"
    assert tree(tmp_path) == before


def test_a_run_path_without_permission(tmp_path):
    if os.geteuid() != 0 or shutil.which("setpriv") is None:
        pytest.skip("needs root and setpriv to run mdarqn without CAP_DAC_OVERRIDE (a real EACCES)")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    line = one_line(mdarqn("campaign", "new", str(locked / "a" / "run"), "--config", str(SMOKE), check=False,
                           wrap=NO_DAC))
    assert line == f"error: {locked}/a/run: cannot create the run directory (Permission denied)"
    (locked / "run").mkdir(mode=0o555)  # exists, empty, not writable
    line = one_line(mdarqn("campaign", "new", str(locked / "run"), "--config", str(SMOKE), check=False, wrap=NO_DAC))
    assert line == f"error: {locked}/run: cannot write the campaign there (Permission denied)"
    assert tree(locked) == {"run": ""}


@pytest.fixture(scope="module")
def campaign(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("c") / "smoke"
    mdarqn("campaign", "new", str(run), "--config", str(SMOKE))
    return run


@pytest.mark.parametrize("until", ["0", "4", "-1"])
def test_until_day_outside_the_campaign(campaign, until):
    before = tree(campaign)
    line = one_line(mdarqn("campaign", "run", "--run", str(campaign), "--until-day", until, check=False))
    assert line == f"error: --until-day {until}: this campaign has days 1..3"
    assert tree(campaign) == before


def test_recorded_logs_are_checked_at_campaign_new(tmp_path, campaign):
    not_log = tmp_path / "notes.mcap"
    not_log.write_text("hello")
    before = tree(tmp_path)
    for log, want in [(tmp_path / "missing.mcap", "no such interaction log (--logs / env.logs)"),
                      (not_log, "not an interaction log (not an MCAP file (bad magic))"),
                      (campaign / "campaign.yaml", "not an interaction log (not an MCAP file (bad magic))")]:
        line = one_line(mdarqn("campaign", "new", str(tmp_path / "rec"), "--config", str(SMOKE), "--env",
                               "recorded", "--logs", str(log), check=False))
        assert line == f"error: {log}: {want}"
    assert tree(tmp_path) == before


def test_a_hand_edited_campaign_yaml_is_refused_naming_the_key(tmp_path):
    run = tmp_path / "smoke"
    mdarqn("campaign", "new", str(run), "--config", str(SMOKE))
    frozen = yaml.safe_load((run / "campaign.yaml").read_text())
    frozen["config"]["learn"]["lr"] = 0.001
    (run / "campaign.yaml").write_text(yaml.safe_dump(frozen, sort_keys=True))
    before = tree(run)
    for cmd in (("campaign", "resume", "--run", str(run)), ("campaign", "status", "--run", str(run)),
                ("day", "run", "--day", "1", "--run", str(run))):
        line = one_line(mdarqn(*cmd, check=False))
        assert line == (f"error: {run}/campaign.yaml: edited after it was frozen (learn.lr: 0.00025 -> 0.001); a "
                        f"campaign's config cannot change: start a new campaign (or `mdarqn campaign fork`) with "
                        f"the new value")
    assert tree(run) == before


def test_two_concurrent_campaign_new_on_one_path(tmp_path):
    """Both processes start together, many times: exactly one creates the campaign, the other gets one line."""
    for i in range(4):
        run = tmp_path / f"c{i}"
        cmd = [sys.executable, "-m", "mdarqn_cli", "campaign", "new", str(run), "--config", str(SMOKE)]
        procs = [subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                 for _ in range(2)]
        outs = [(p.wait(timeout=120), *p.communicate()) for p in procs]
        codes = sorted(rc for rc, _, _ in outs)
        assert codes == [0, 2], outs
        (loser,) = [err for rc, _, err in outs if rc == 2]
        assert len(loser.strip().splitlines()) == 1 and "Traceback" not in loser, loser
        # Three honest wordings, by how far the winner had got: done, running with its pid written, or
        # holding the lock before its pid is on disk.
        assert any(w in loser for w in ("a campaign already exists here", "campaign is in use by pid",
                                        "campaign is in use by another process that is just starting")), loser
        assert [e["event"] for e in events(run)] == ["campaign_created"]
        assert mdarqn("campaign", "status", "--run", str(run), "--json").returncode == 0


def test_code_change_refusal_with_a_real_source_edit(tmp_path, campaign):
    """The campaign was frozen by this checkout; a copy of the package with one edited source file refuses it."""
    other = tmp_path / "other"
    shutil.copytree(ROOT / "mdarqn_cli", other / "mdarqn_cli", ignore=shutil.ignore_patterns("__pycache__"))
    src = other / "mdarqn_cli" / "protocol" / "stages" / "augment.py"
    src.write_text(src.read_text().replace("FORMAT = 1", "FORMAT = 1  # an edit"))
    env = {**os.environ, "PYTHONPATH": str(other)}
    before = tree(campaign)
    cmd = [sys.executable, "-m", "mdarqn_cli", "campaign", "resume", "--run", str(campaign)]
    r = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True)
    line = one_line(r)
    frozen = yaml.safe_load((campaign / "campaign.yaml").read_text())
    assert line.startswith(f"error: {campaign}: refused: this campaign was frozen with mdarqn ")
    assert f"code {frozen['code_fingerprint'][:12]}) and the installed code is " in line
    assert "--accept-code-change" in line
    assert tree(campaign) == before
    r = subprocess.run([*cmd[:-3], "status", "--run", str(campaign)], cwd=tmp_path, env=env, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr  # reading a campaign needs no matching code
