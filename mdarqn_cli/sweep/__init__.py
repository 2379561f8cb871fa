"""Sweeps: grids of campaigns over a base config (DESIGN.md section 7), on local processes or Ray."""

from mdarqn_cli.sweep.engine import SweepResult, member_rows, run_sweep, write_resolved
from mdarqn_cli.sweep.spec import Member, SweepSpec, load_spec

__all__ = ["Member", "SweepResult", "SweepSpec", "load_spec", "member_rows", "run_sweep", "write_resolved"]
