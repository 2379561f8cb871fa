"""The Ray backend (`pip install .[ray]`): one Ray core task per member (DESIGN.md section 7).

`ray.init()` with no configuration starts a local Ray on this machine; `--address` joins an existing
cluster (every node then needs this package installed and the sweep directory on shared storage). Each
task asks for the member's CPUs and accelerator share. A task whose worker process dies is retried by
Ray (`max_retries`), as is one that raises (`retry_exceptions`); either way the retry resumes the
member's campaign. `max_calls=1` gives every attempt a fresh worker process, as the local backend does,
so no GL context or memory outlives a member.
"""

from __future__ import annotations

import socket
from collections.abc import Callable
from typing import Any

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


def run_ray(jobs: list[dict[str, Any]], *, retries: int, resources: Callable[[dict[str, Any]], tuple[float, float]],
            address: str | None = None,
            on_result: Callable[[dict[str, Any], int], None] | None = None) -> dict[str, dict[str, Any]]:
    """Submit every job as a Ray task and collect the results as they finish.

    `resources(job)` gives (num_cpus, num_gpus) for a job. Returns the last result per member name; the
    attempt count is filled in by the caller (from the member's own attempt records).
    """
    ray = preflight(address)
    started_here = False
    if not ray.is_initialized():
        try:
            ray.init(address=address) if address else ray.init()
        except (ConnectionError, RuntimeError, ValueError) as e:
            raise UserError(f"--address {address}: cannot reach a Ray cluster ({str(e).splitlines()[0]})"
                            if address else f"cannot start a local Ray ({str(e).splitlines()[0]})") from None
        started_here = True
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
