"""One process per campaign: an fcntl lock on `<run>/lock` naming its holder (DESIGN.md section 3).

The kernel releases an flock when its holder dies, so a stale lock file from a killed process is simply
taken over; its old contents only serve the message shown to a second, refused process.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import time
from pathlib import Path

from mdarqn_cli.errors import UserError

LOCK_FILE = "lock"


class CampaignLocked(UserError):
    """Another live process holds this campaign."""


class CampaignLock:
    """Context manager holding the campaign's lock for the life of this process's work."""

    def __init__(self, run_dir: Path):
        self.path = Path(run_dir) / LOCK_FILE
        self._fd: int | None = None

    def acquire(self) -> None:
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_holder(fd)
            os.close(fd)
            if not holder:  # it took the lock an instant ago and has not written its name yet
                raise CampaignLocked(f"{self.path.parent}: campaign is in use by another process that is just "
                                     f"starting; wait for it or stop it") from None
            raise CampaignLocked(
                f"{self.path.parent}: campaign is in use by pid {holder.get('pid', '?')} on "
                f"{holder.get('host', '?')} since {holder.get('since', '?')}; wait for it or stop it") from None
        info = {"pid": os.getpid(), "host": socket.gethostname(),
                "since": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(info) + "\n").encode(), 0)
        os.fsync(fd)
        self._fd = fd

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> CampaignLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def _read_holder(fd: int) -> dict:
    try:
        raw = os.pread(fd, 4096, 0).decode(errors="replace")
        return json.loads(raw) if raw.strip() else {}
    except (OSError, ValueError):
        return {}


def read_holder(run_dir: str | Path) -> dict:
    """What the lock file says of its last holder (pid, host, since); {} when absent or unreadable.

    Read only: never takes the lock, so the holder may have died since (see `live_holder`)."""
    try:
        raw = (Path(run_dir) / LOCK_FILE).read_text()
        info = json.loads(raw) if raw.strip() else {}
    except (OSError, ValueError):
        return {}
    return info if isinstance(info, dict) else {}


def live_holder(run_dir: str | Path) -> int | None:
    """The pid of the lock's last holder if that process is alive on this host, else None."""
    info = read_holder(run_dir)
    pid = info.get("pid")
    if not isinstance(pid, int) or info.get("host") != socket.gethostname():
        return None
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, PermissionError):
        return None
    return pid
