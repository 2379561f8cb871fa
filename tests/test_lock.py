"""One process per campaign: a second is refused naming the holder; a dead holder's lock is recovered."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from mdarqn_cli.protocol.lock import CampaignLock, CampaignLocked

HOLD = """
import sys, time
from mdarqn_cli.protocol.lock import CampaignLock
l = CampaignLock(sys.argv[1]); l.acquire(); print("held", flush=True); time.sleep(60)
"""


def _holder(path):
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(path)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "held"
    return p


def test_second_process_refused_naming_holder(tmp_path):
    p = _holder(tmp_path)
    try:
        with pytest.raises(CampaignLocked) as e:
            CampaignLock(tmp_path).acquire()
        msg = str(e.value)
        assert f"pid {p.pid}" in msg and os.uname().nodename in msg and "since 20" in msg
    finally:
        p.kill()
        p.wait()


def test_stale_lock_of_a_killed_process_is_recovered(tmp_path):
    p = _holder(tmp_path)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    assert (tmp_path / "lock").read_text()  # the dead holder's note is still there
    deadline = time.time() + 5
    while True:
        try:
            lock = CampaignLock(tmp_path)
            lock.acquire()
            break
        except CampaignLocked:
            assert time.time() < deadline
            time.sleep(0.05)
    assert f'"pid": {os.getpid()}' in (tmp_path / "lock").read_text()
    lock.release()
