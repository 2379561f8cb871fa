"""The cluster path as a lab uses it (issue 13): a real two-node Ray cluster on this machine (loopback only),
the smoke sweep run against it with `--address`, one node killed mid-sweep, the sweep resumed, and a worker
that cannot see the sweep directory refused in one line.

Both nodes and the `mdarqn` driver import a frozen copy of the package (PYTHONPATH, set before the nodes
start so that their workers inherit it): a campaign refuses to resume under changed code. Loopback only:
Ray turns a 127.0.0.1 address into this machine's external address unless told it runs without a network
(RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0, which also keeps every node on 127.0.0.1).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from cli import events, hashes  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "experiments" / "sweeps" / "smoke.yaml"
MEMBERS = ("mdarqn-aug", "mdarqn")

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(os.environ.get("MDARQN_SLOW") != "1",
                                 reason="starts a two-node Ray cluster and runs the smoke sweep on it three times "
                                        "(2-3 minutes on 2 cores): set MDARQN_SLOW=1")]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A Ray head of one CPU on 127.0.0.1 and the environment its workers and the driver share."""
    from ray.cluster_utils import Cluster

    tmp = tmp_path_factory.mktemp("cluster")
    snap = tmp / "pkg"
    shutil.copytree(ROOT / "mdarqn_cli", snap / "mdarqn_cli", ignore=shutil.ignore_patterns("__pycache__"))
    fixed = dict(PYTHONPATH=str(snap), RAY_USAGE_STATS_ENABLED="0", MUJOCO_GL="egl",
                 RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0")
    saved = {k: os.environ.get(k) for k in fixed}
    os.environ.update(fixed)
    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "node_ip_address": "127.0.0.1",
                                                      "include_dashboard": False})
    try:
        yield c, tmp, dict(os.environ)
    finally:
        c.shutdown()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def sweep(address: str, out: Path, cwd: Path, env: dict, wait: bool = True) -> subprocess.Popen:
    """`mdarqn sweep smoke --backend ray --address ADDRESS --out OUT --quiet` as a real process."""
    p = subprocess.Popen([sys.executable, "-m", "mdarqn_cli", "sweep", str(SMOKE), "--backend", "ray",
                          "--address", address, "--out", str(out), "--quiet"], cwd=cwd, env=env, text=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    if wait:
        p.wait(timeout=300)
    return p


def attempts(out: Path) -> list[dict]:
    path = out / "sweep_events.jsonl"
    if not path.is_file():
        return []
    return [e for e in map(json.loads, path.read_text().splitlines()) if e["event"] == "member_attempt"]


def test_sweep_runs_on_both_nodes_and_resumes_after_one_is_killed(cluster):
    c, tmp, env = cluster
    worker = c.add_node(num_cpus=1, node_ip_address="127.0.0.1")
    head_id, worker_id = c.head_node.node_id, worker.node_id
    assert c.address.startswith("127.0.0.1:")

    # An uninterrupted sweep: one member per node (each asks for the node's only CPU).
    ref = tmp / "ref"
    p = sweep(c.address, ref, tmp, env)
    out, err = p.communicate()
    assert p.returncode == 0, err[-3000:]
    lines = [json.loads(line) for line in out.splitlines()]  # --quiet: JSON lines only
    assert lines[-1]["event"] == "sweep_finished" and lines[-1]["ok"] is True
    assert {e["node_id"] for e in attempts(ref)} == {head_id, worker_id}
    assert {e["node_ip"] for e in attempts(ref)} == {"127.0.0.1"}

    # The same sweep again; the worker node dies while its member is past collect.
    run = tmp / "run"
    p = sweep(c.address, run, tmp, env, wait=False)
    deadline, victim = time.monotonic() + 240, None
    while time.monotonic() < deadline and p.poll() is None:
        on_worker = [e["member"] for e in attempts(run) if e["node_id"] == worker_id]
        if on_worker:
            victim = on_worker[0]
            done = (run / victim / "events.jsonl").is_file() and any(
                e["event"] == "stage_finished" and e["stage"] == "collect" for e in events(run / victim))
            if done:
                break
        time.sleep(0.2)
    assert victim is not None and p.poll() is None, "no member reached the worker node before the sweep ended"
    c.remove_node(worker, allow_graceful=False)
    p.wait(timeout=300)
    # Ray retried the killed task on the head (the spec's retries: 1), or the sweep reported it failed;
    # either way rerunning the same command finishes every member.
    again = sweep(c.address, run, tmp, env)
    _, err = again.communicate()
    assert again.returncode == 0, err[-3000:]

    tries = [e for e in attempts(run) if e["member"] == victim]
    assert len(tries) >= 2 and tries[0]["node_id"] == worker_id and tries[-1]["node_id"] == head_id
    ev = events(run / victim)
    started = [(e["day"], e["stage"]) for e in ev if e["event"] == "stage_started"]
    assert started.count((1, "collect")) == 1  # collect was done before the kill: the resume did not redo it
    assert len(started) > len(set(started))  # the stage the kill interrupted was started again
    for m in MEMBERS:  # resumed results are the uninterrupted sweep's, byte for byte
        assert hashes(run / m) == hashes(ref / m), m


def test_sweep_refuses_a_directory_a_worker_cannot_see(cluster):
    c, tmp, env = cluster
    if shutil.which("unshare") is None or subprocess.run(["unshare", "-rm", "true"]).returncode != 0:
        pytest.skip("needs unshare -rm (user and mount namespaces) to hide a directory from one node")
    hidden = tmp / "hidden"
    hidden.mkdir()
    # A worker node whose view of the file system lacks `hidden` (an empty tmpfs is mounted over it there),
    # started the way Cluster.add_node starts one, inside its own user and mount namespaces.
    join = (f"import time, ray._private.node as n, ray._private.parameter as p\n"
            f"params = p.RayParams(gcs_address={c.address!r}, node_ip_address='127.0.0.1', num_cpus=1, num_gpus=0, "
            f"object_store_memory=150 * 1024 * 1024, min_worker_port=0, max_worker_port=0, "
            f"include_log_monitor=False, node_manager_port=0)\n"
            f"node = n.Node(params, head=False, shutdown_at_exit=True, spawn_reaper=True)\n"
            f"while True:\n    time.sleep(1)\n")
    node = subprocess.Popen(["unshare", "-rm", "sh", "-c", 'mount -t tmpfs none "$0" && exec "$1" -c "$2"',
                             str(hidden), sys.executable, join],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while sum(n["Alive"] for n in c.global_state.node_table()) < 2:
            assert time.monotonic() < deadline and node.poll() is None, "the second node did not join"
            time.sleep(0.5)
        out = hidden / "sweep"
        p = sweep(c.address, out, tmp, env)
        _, err = p.communicate()
        lines = err.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and "Traceback" not in err, err[-3000:]
        assert lines[0].startswith(f"error: --out {out}: Ray node 127.0.0.1 ") and "cannot use it" in lines[0]
        assert "every node mounts at the same path" in lines[0]
        assert not out.exists()  # refused before anything was written
    finally:
        os.killpg(node.pid, signal.SIGTERM)
        node.wait(timeout=60)
