"""Usage mistakes from the command line (issue 14): one line on stderr, exit 2, never a traceback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def pythonpath() -> str:
    """This checkout first, then whatever the caller put on the path (another typer, say)."""
    return os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])


def mdarqn(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": pythonpath()}
    return subprocess.run([sys.executable, "-m", "mdarqn_cli", *args], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=120)


# (argv, a piece the one line must hold): each a mistake a newcomer made (issue 14)
MISTAKES = [
    (["campaign", "new", "x", "--confg", "paper"], "--config"),  # click's "did you mean"
    (["campaign", "news"], "'new'"),
    (["campaing", "new"], "'campaign'"),
    (["day", "run", "--day", "two"], "--day"),
    (["campaign", "new", "x", "--penalty", "abc"], "--penalty"),
    (["day", "run", "--run", "R"], "--day"),
    (["campaign", "new"], "NAME"),
    (["report"], "PATH"),
    (["campaign", "status", "--jsn"], "--json"),
]


@pytest.mark.parametrize(("argv", "piece"), MISTAKES, ids=[" ".join(a) for a, _ in MISTAKES])
def test_usage_mistake_is_one_line_and_exit_2(argv, piece, tmp_path):
    r = mdarqn(*argv, cwd=tmp_path)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("error: ") and piece in lines[0], lines[0]
    assert "Traceback" not in r.stderr + r.stdout
    assert r.stdout == ""


@pytest.mark.parametrize("argv", [[], ["-h"], ["--help"], ["campaign"], ["campaign", "new", "-h"]])
def test_help_exits_0_on_stdout(argv, tmp_path):
    r = mdarqn(*argv, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.lstrip().startswith("Usage: mdarqn") and r.stderr == ""


def test_help_metavars_are_readable(tmp_path):
    out = mdarqn("campaign", "new", "--help", cwd=tmp_path).stdout
    assert "--augment / --no-augment" in out and "KEY=VALUE" in out
    assert "<bool>" not in out and "<list[str]>" not in out
