"""The Ray backend (`pip install .[ray]`): one Ray core task per member (DESIGN.md section 7).

`ray.init()` with no configuration starts a local Ray on this machine; `--address` joins an existing
cluster (every node then needs this package installed and the sweep directory on shared storage: before
anything is submitted, a probe on every node checks both, and the sweep is refused in one line otherwise). Each
task asks for the member's CPUs and accelerator share. A task whose worker process dies is retried by
Ray (`max_retries`), as is one that raises (`retry_exceptions`); either way the retry resumes the
member's campaign. `max_calls=1` gives every attempt a fresh worker process, as the local backend does,
so no GL context or memory outlives a member.
"""

from __future__ import annotations

import logging
import os
import socket
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mdarqn_cli import __version__
from mdarqn_cli.errors import UserError
from mdarqn_cli.sweep.member import run_member


def _import_ray():
    try:
        import ray
    except ImportError:
        raise UserError("--backend ray needs Ray: pip install 'mdarqn[ray]' (or pip install 'ray>=2.40')") from None
    return ray


def check_reachable(address: str, timeout: float = 5.0) -> None:
    """Fail fast with one line when `--address host:port` does not answer (Ray itself waits minutes)."""
    if address in ("auto", "local"):
        return
    hostport = address.split("://", 1)[-1].rstrip("/")
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise UserError(f"--address {address}: expected HOST:PORT (or ray://HOST:PORT, or auto)")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as e:
        raise UserError(f"--address {address}: no Ray cluster answers there ({e.strerror or e})") from None


def preflight(address: str | None):
    """Ray, importable, and the cluster at `address` reachable: checked before the sweep writes anything."""
    ray = _import_ray()
    if address and not ray.is_initialized():
        check_reachable(address)
    return ray


def connect(address: str | None) -> bool:
    """Join the cluster at `address` (or start a local Ray) unless this process is already connected;
    True when this call connected (the caller then shuts Ray down)."""
    ray = preflight(address)
    if ray.is_initialized():
        return False
    try:
        # WARNING: Ray's "connecting to ..." lines stay out of a refusal's one line and of --quiet's stderr
        ray.init(address=address, logging_level=logging.WARNING) if address else ray.init(
            logging_level=logging.WARNING)
    except (ConnectionError, RuntimeError, ValueError) as e:
        raise UserError(f"--address {address}: cannot reach a Ray cluster ({str(e).splitlines()[0]})"
                        if address else f"cannot start a local Ray ({str(e).splitlines()[0]})") from None
    return True


TOKEN_PREFIX = ".mdarqn-visible-"
PROBE_TIMEOUT_S = 120.0


def probe_node(out: str, token_name: str, token: str) -> dict[str, Any]:
    """Run on one node: does it see the sweep directory the driver sees (the token file the driver wrote
    there, with its contents), can it write there, and which mdarqn version does it run?"""
    from mdarqn_cli.sweep.member import where

    root, problem = Path(out), None
    try:
        if not root.is_dir():
            problem = "no such directory there"
        elif not (root / token_name).is_file() or (root / token_name).read_text() != token:
            problem = "a different directory is at that path there, not the one this machine sees"
        else:
            probe = root / f"{token_name}.{os.getpid()}"
            probe.write_text(token)
            probe.unlink()
    except OSError as e:
        problem = f"{e.strerror or e}"
    return {**where(), "problem": problem, "version": __version__}


def check_nodes(out: Path, timeout: float = PROBE_TIMEOUT_S) -> int:
    """Refuse (one UserError line) a sweep directory that some alive node cannot see and write at the same path,
    or a node that runs another mdarqn version. Returns the number of nodes that answered."""
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    token_name, token = f"{TOKEN_PREFIX}{uuid.uuid4().hex[:12]}", uuid.uuid4().hex
    (out / token_name).write_text(token)
    try:
        probe = ray.remote(num_cpus=0, max_retries=0)(probe_node)
        nodes = [n for n in ray.nodes() if n.get("Alive")]
        refs = [probe.options(scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False),
                              name="mdarqn-sweep:probe").remote(str(out), token_name, token) for n in nodes]
        answers: list[dict[str, Any] | None] = []
        end = time.monotonic() + timeout
        for ref in refs:
            try:
                answers.append(ray.get(ref, timeout=max(1.0, end - time.monotonic())))
            except ray.exceptions.TaskUnschedulableError:
                answers.append(None)  # a node that died and is not yet marked dead: it runs no member either
            except ray.exceptions.GetTimeoutError:
                raise UserError(f"--out {out}: not every Ray node answered the visibility check within "
                                f"{timeout:.0f} s") from None
            except ray.exceptions.RayError as e:
                raise UserError(f"--out {out}: the visibility check failed on a Ray node "
                                f"({str(e).strip().splitlines()[-1][:200]})") from None
    finally:
        (out / token_name).unlink(missing_ok=True)
    for node, a in zip(nodes, answers, strict=True):
        if a is None:
            continue
        who = f"Ray node {node.get('NodeManagerAddress', '?')} ({a['host']})"
        if a["problem"]:
            raise UserError(f"--out {out}: {who} cannot use it ({a['problem']}): put the sweep directory on "
                            f"storage that every node mounts at the same path")
        if a["version"] != __version__:
            raise UserError(f"{who} runs mdarqn {a['version']}, this machine {__version__}: install the same "
                            f"version on every node")
    return sum(a is not None for a in answers)


def run_ray(jobs: list[dict[str, Any]], *, retries: int, resources: Callable[[dict[str, Any]], tuple[float, float]],
            address: str | None = None,
            on_result: Callable[[dict[str, Any], int], None] | None = None) -> dict[str, dict[str, Any]]:
    """Submit every job as a Ray task and collect the results as they finish.

    `resources(job)` gives (num_cpus, num_gpus) for a job. Returns the last result per member name; the
    attempt count is filled in by the caller (from the member's own attempt records).
    """
    ray = preflight(address)
    started_here = connect(address)
    task = ray.remote(max_retries=retries, retry_exceptions=True, max_calls=1)(run_member)
    refs: dict[Any, dict[str, Any]] = {}
    for job in jobs:
        cpus, gpus = resources(job)
        refs[task.options(num_cpus=cpus, num_gpus=gpus, name=f"mdarqn-sweep:{job['name']}").remote(job)] = job
    final: dict[str, dict[str, Any]] = {}
    try:
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for ref in ready:
                job = refs.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayError as e:
                    text = str(e).strip().splitlines()
                    cause = next((ln for ln in reversed(text) if ln.strip()), type(e).__name__)
                    result = {"name": job["name"], "status": "failed", "final": True,
                              "error": f"{type(e).__name__}: {cause.strip()}"[:300]}
                if on_result:
                    on_result(result, 0)
                final[job["name"]] = result
    finally:
        for ref in refs:
            ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()
    return final
