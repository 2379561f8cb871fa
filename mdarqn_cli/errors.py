"""Errors a user can cause: the CLI prints them as one line and exits with code 2."""

from __future__ import annotations


class UserError(Exception):
    """A mistake in the user's input (a path, a flag, a config value, a file that fails validation)."""


class DataError(UserError):
    """An input file that fails validation (a corrupt log, a wrong-size frame, a bad weights file)."""


class StageFailed(Exception):
    """Not the user's mistake, but something a resume recovers from (a worker process killed mid-stage):
    the CLI prints it as one line and exits with code 1; everything checkpointed so far is kept."""


class DamagedArtifact(StageFailed):
    """A published artifact whose bytes no longer match the hash its stage's DONE.json recorded."""


#: errno values that mean "the machine refused the write", not a bug: a full disk or quota, no permission,
#: a read-only filesystem.
_NO_SPACE = {28: "ENOSPC", 122: "EDQUOT"}
_NO_PERMISSION = {13: "EACCES", 1: "EPERM", 30: "EROFS"}


def _errno_of(e: BaseException) -> tuple[int | None, str | None]:
    """(errno, filename) of an OSError, or of a library error that only carries the OS error in its text
    (safetensors: "... No space left on device (os error 28)")."""
    if isinstance(e, OSError) and e.errno is not None:
        return e.errno, e.filename if isinstance(e.filename, str) else None
    import re

    m = re.search(r"os error (\d+)", str(e))
    return (int(m.group(1)), None) if m else (None, None)


def _device_of(path: str) -> str:
    """The filesystem holding `path`, as 'SOURCE at MOUNTPOINT' from /proc/self/mounts (else the path's root)."""
    import os

    p = os.path.abspath(path)
    best = ("", "/")
    try:
        with open("/proc/self/mounts") as f:
            for line in f:
                parts = line.split()
                if len(parts) < 2:
                    continue
                mnt = parts[1].replace("\\040", " ")
                if (p == mnt or p.startswith(mnt.rstrip("/") + "/")) and len(mnt) >= len(best[1]):
                    best = (parts[0], mnt)
    except OSError:
        return "/"
    return f"{best[0]} at {best[1]}" if best[0] else best[1]


def fault_line(e: BaseException, writing: str | None = None, run: str | None = None) -> str | None:
    """The one line for a write the machine refused (ENOSPC, EDQUOT, EACCES, EPERM, EROFS) anywhere in
    `e`'s chain, naming the device and the file (`writing` when the error carries none); None otherwise.

    Nothing is deleted on the way out: what was published stays, work in progress stays where a resume
    finds it, so the fix is to make room (or fix the permission) and resume.
    """
    seen: set[int] = set()
    cur: BaseException | None = e
    while cur is not None and id(cur) not in seen:
        seen.add(id(cur))
        code, name = _errno_of(cur)
        if code in _NO_SPACE or code in _NO_PERMISSION:
            target = name or writing or "a file"
            resume = f"`mdarqn campaign resume --run {run}`" if run else "`mdarqn campaign resume`"
            device = _device_of(target) if target != "a file" else "the disk"
            if code in _NO_SPACE:
                return f"no space left on {device} while writing {target}; free space and run {resume}"
            what = "read-only filesystem" if code == 30 else "permission denied"
            return f"{what} on {device} while writing {target}; fix the permissions and run {resume}"
        cur = cur.__cause__ or cur.__context__
    return None


class WriteRefused(StageFailed):
    """The machine refused a write (a full disk, no permission): one line, exit 1, resumable."""
