"""The whole benchmark in one run (issue 6): figures of this machine, ratios against its measured peak.

Sections: machine, peak, learner (MDARQN and MDQN, fp32 and bf16, CPU and CUDA when present, plus the
reference learner), decision latency, collect (1 and N workers), logs (MCAP write / read), replay,
memory (peak RSS of a learn day in a subprocess) and projection (a paper-scale campaign's wall time).
`quick=True` shrinks every size so the whole run takes seconds to a minute; its figures are not
representative and say so (`"quick": true`). `learn_day=True` adds a measured paper-scale learn day
(section "learn_day": 800 updates of both streams over a 3,750-experience memory, as the stage runs them;
5-10 minutes on 2 cores) beside the projection.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mdarqn_cli.bench.collect import collect_rate
from mdarqn_cli.bench.learner import learner_rate
from mdarqn_cli.bench.logs import read_log, replay_rate, write_log
from mdarqn_cli.bench.peak import matmul_peak_timed, peak_measured

SECTIONS = ("machine", "peak", "learner", "decision", "collect", "logs", "replay", "memory", "projection")
#: A paper-scale replay memory: 3,750 experiences (plus the successor of the newest), two variants each.
PAPER_MEMORY_STEPS = 3751
PAPER_MEMORY_ROWS = 2 * 3750
#: Paper-scale figures (DESIGN.md section 4, experiments/paper.yaml).
PAPER_UPDATES_PER_DAY = 800
PAPER_MINIBATCH = 25
PAPER_EVAL_DECISIONS = 560 + 200


def _sizes(quick: bool) -> dict[str, int]:
    if quick:
        return dict(n=256, peak_repeats=2, batch=2, repeats=1, collect_steps=2, workers=2, log_steps=12,
                    samples=8, minibatch=4, mem_updates=1, decisions=2)
    return dict(n=2048, peak_repeats=5, batch=PAPER_MINIBATCH, repeats=3, collect_steps=20, workers=2,
                log_steps=400, samples=500, minibatch=PAPER_MINIBATCH, mem_updates=20, decisions=10)


def machine() -> dict[str, Any]:
    """What the figures were measured on, including the load other processes put on it."""
    from mdarqn_cli.allocator import tune_allocator
    from mdarqn_cli.hardware import cpu_has_bf16

    return {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
            "allocator_tuned": tune_allocator(),
            "torch_threads": torch.get_num_threads(), "torch": torch.__version__,
            "cpu_capability": torch.backends.cpu.get_cpu_capability(), "bf16_units": cpu_has_bf16(),
            "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
            "load_average": list(os.getloadavg())}


def peak(sz: dict[str, int], devices: list[str]) -> dict[str, Any]:
    """Per device: fp32 and bf16 GFLOP/s of a matrix product, the seconds of its best call, and whether that
    was long enough to be a measurement (`peak_measured`)."""
    out: dict[str, Any] = {}
    for d in devices:
        out[d] = {"n": sz["n"]}
        for prec, dtype in (("fp32", torch.float32), ("bf16", torch.bfloat16)):
            gflops, sec = matmul_peak_timed(dtype, sz["n"], sz["peak_repeats"], d)
            out[d].update({f"{prec}_gflops": gflops, f"{prec}_seconds": sec, f"{prec}_measured": peak_measured(sec)})
    return out


def mark_mfu(rows: list[dict[str, Any]], peaks: dict[str, Any]) -> None:
    """`mfu_measured` on each learner row: its peak was measured and the learner does not exceed it (an MFU
    above 100 % says the peak was not the machine's peak)."""
    for r in rows:
        prec = "fp32" if r["reference"] else r["precision"]
        p = peaks[r["device"]]
        r["mfu_measured"] = r.get("mfu") is not None and peak_measured(p.get(f"{prec}_seconds"), r["gflops"],
                                                                        p[f"{prec}_gflops"])


#: The `agent.downsample` factor the learner section also times, beside the paper's full crop (README "A smaller
#: image"): its row carries `speedup_vs_full_crop`, the paper's fp32 update time over its own, measured in one run.
BENCH_DOWNSAMPLE = 3


def learner(sz: dict[str, int], devices: list[str], peaks: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for d in devices:
        for model in ("mdarqn", "mdqn"):
            timed = {prec: learner_rate(model, prec, sz["batch"], sz["repeats"], peaks[d][f"{prec}_gflops"], device=d)
                     for prec in ("fp32", "bf16")}
            ref = learner_rate(model, "fp32", sz["batch"], sz["repeats"], peaks[d]["fp32_gflops"], device=d,
                               reference=True)
            for r in timed.values():
                r["speedup_vs_reference"] = ref["seconds_per_update"] / r["seconds_per_update"]
            rows.extend([*timed.values(), ref])
            if model == "mdarqn":
                paper = timed["fp32"]  # this device's fp32 MDARQN row, full crop
                pooled = learner_rate(model, "fp32", sz["batch"], sz["repeats"], peaks[d]["fp32_gflops"], device=d,
                                      downsample=BENCH_DOWNSAMPLE)
                pooled["speedup_vs_reference"] = ref["seconds_per_update"] / pooled["seconds_per_update"]
                pooled["speedup_vs_full_crop"] = paper["seconds_per_update"] / pooled["seconds_per_update"]
                rows.append(pooled)
    mark_mfu(rows, peaks)
    return rows


def decision(sz: dict[str, int]) -> list[dict[str, Any]]:
    """Latency of one decision: both streams, 8 frames each, batch 1, centre crop and fusion included."""
    from mdarqn_cli.agent.agent import DualStreamAgent

    rng = np.random.default_rng(0)
    obs = {"gray": rng.integers(0, 256, (8, 240, 320), dtype=np.uint8),
           "depth": rng.integers(0, 5000, (8, 240, 320), dtype=np.uint16)}
    out = []
    default = torch.get_num_threads()
    for threads in sorted({1, default}):
        torch.set_num_threads(threads)
        for prec in ("fp32", "bf16"):
            agent = DualStreamAgent(precision=prec)
            agent.act(obs, 0.0, rng)
            times = []
            for _ in range(sz["decisions"]):
                t0 = time.perf_counter()
                agent.act(obs, 0.0, rng)
                times.append(time.perf_counter() - t0)
            out.append({"precision": prec, "threads": threads, "median_ms": statistics.median(times) * 1e3,
                        "best_ms": min(times) * 1e3, "decisions": len(times)})
    torch.set_num_threads(default)
    return out


def learn_run(log: Path, updates: int, minibatch: int) -> dict[str, Any]:
    """A learn day (`bench.memday`) in a fresh interpreter, so this process's state does not count."""
    cmd = [sys.executable, "-m", "mdarqn_cli.bench.memday", str(log), str(updates), str(minibatch),
           str(torch.get_num_threads())]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"learn-day benchmark failed: {res.stderr.strip().splitlines()[-1:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def memory(log: Path, sz: dict[str, int]) -> dict[str, Any]:
    """Peak RSS of a shortened learn day (the memory holds an index and bounded caches, not the frames)."""
    out = learn_run(log, sz["mem_updates"], sz["minibatch"])
    out["shortened"] = f"{out['updates']} of {PAPER_UPDATES_PER_DAY} updates, one log of {out['experiences']} " \
                       "experiences (replay holds an index and a bounded frame cache)"
    return out


def expected_distinct_rows(rows: int, draws: int) -> float:
    """E[distinct rows] after `draws` uniform draws with replacement from `rows`: rows (1 - (1 - 1/rows)^draws)."""
    return rows * (1.0 - (1.0 - 1.0 / rows) ** draws)


def projection(res: dict[str, Any]) -> dict[str, Any]:
    """Wall time of experiments/paper.yaml from the measured rates (learner at the campaign precision)."""
    from mdarqn_cli.config import resolve
    from mdarqn_cli.protocol.stages.common import resolved_precision

    cfg = resolve(None, overrides=["precision=auto"])
    prec = resolved_precision(cfg)
    rate = {r["model"]: r for r in res["learner"] if r["device"] == "cpu" and not r["reference"]
            and r["precision"] == prec and r.get("downsample", 1) == 1}["mdarqn"]
    steps = sum(cfg.collect.steps_per_day)
    days = len(cfg.collect.steps_per_day)
    collect_best = max((c for c in res["collect"] if c["as_collect_stage_runs"]), key=lambda c: c["steps_per_s"])
    # The learn stage: every update decodes s and updates both streams with cached targets; each distinct
    # row drawn in the day once decodes s' and runs both target networks (protocol.stages.learn).
    n_streams = len(cfg.agent.streams)
    rp = res["replay"]
    distinct = expected_distinct_rows(PAPER_MEMORY_ROWS, PAPER_UPDATES_PER_DAY * PAPER_MINIBATCH)
    learn_updates = PAPER_UPDATES_PER_DAY * (n_streams * rate["seconds_per_update_cached_target"]
                                             + PAPER_MINIBATCH / rp["s_rows_per_s"])
    learn_targets = distinct * (1 / rp["s_next_rows_per_s"] + n_streams * rate["target_seconds_per_row"])
    learn_day = learn_updates + learn_targets
    measured = res.get("learn_day")
    # A measured learn day (--learn-day) beats the sum of its parts: the parts are best-of-N micro-timings
    # and miss cache pollution, thread contention and noise (here the measured day ran ~1.5x the projection).
    learn_day_used = measured["seconds"] * PAPER_UPDATES_PER_DAY / measured["updates"] if measured else learn_day
    dec = min(d["median_ms"] for d in res["decision"] if d["precision"] == prec) / 1e3
    collect_total = steps / collect_best["steps_per_s"]
    evaluate_total = days * PAPER_EVAL_DECISIONS * dec
    total = collect_total + days * learn_day_used + evaluate_total
    return {"precision": prec, "days": days, "steps": steps, "collect_workers": collect_best["workers"],
            "collect_day_2009_s": 2009 / collect_best["steps_per_s"], "learn_day_s": learn_day,
            "learn_day_updates_s": learn_updates, "learn_day_targets_s": learn_targets,
            "learn_day_distinct_rows": distinct, "learn_day_measured": measured is not None,
            "collect_s": collect_total, "learn_s": days * learn_day_used, "evaluate_s": evaluate_total,
            "total_s": total, "total_h": total / 3600,
            "note": "evaluate counted as its decisions only (test set and live steps); live rendering not"}


def run_bench(quick: bool = False, out: Path | None = None, progress=print, learn_day: bool = False) -> dict[str, Any]:
    """Run every section (and a measured paper-scale learn day if asked); write JSON to `out` if given."""
    sz = _sizes(quick)
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    res: dict[str, Any] = {"quick": quick, "sizes": sz, "started": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                                 time.gmtime())}
    res["machine"] = machine()
    progress("peak ...")
    res["peak"] = peak(sz, devices)
    progress("learner ...")
    res["learner"] = learner(sz, devices, res["peak"])
    progress("decision latency ...")
    res["decision"] = decision(sz)
    progress("collect ...")
    # The stage runs the policy on COLLECT_THREADS torch threads, serial or in N workers (OpenMP passive);
    # the first row, torch's default thread count in one process, is how collect ran before.
    from mdarqn_cli.protocol.stages.collect import COLLECT_THREADS

    threads = torch.get_num_threads()
    rows = [collect_rate(1, sz["collect_steps"], threads=threads, keep=True),
            collect_rate(1, sz["collect_steps"], threads=COLLECT_THREADS),
            collect_rate(sz["workers"], sz["collect_steps"], threads=COLLECT_THREADS, passive=True)]
    records = rows[0]["_records"]
    for r, as_stage in zip(rows, (threads == COLLECT_THREADS, True, True), strict=True):
        r.pop("_records")
        r["as_collect_stage_runs"] = as_stage
    res["collect"] = rows
    with tempfile.TemporaryDirectory(prefix="mdarqn-bench-") as tmp:
        log = Path(tmp) / "bench.mcap"
        progress("logs ...")
        res["logs"] = {"write": write_log(log, records, sz["log_steps"]), "read": read_log(log)}
        progress("replay ...")
        res["replay"] = replay_rate(log, sz["samples"], sz["minibatch"])
        progress("memory ...")
        res["memory"] = memory(log, sz)
        if learn_day:
            progress("paper-scale learn day (5-10 minutes on 2 cores) ...")
            big = Path(tmp) / "paper-memory.mcap"  # quick: the tiny log and update count, to check the path
            write_log(big, records, sz["log_steps"] if quick else PAPER_MEMORY_STEPS)
            res["learn_day"] = learn_run(big, sz["mem_updates"] if quick else PAPER_UPDATES_PER_DAY, sz["minibatch"])
    res["projection"] = projection(res)
    res["machine"]["load_average_end"] = list(os.getloadavg())
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(res, indent=2, sort_keys=True) + "\n")
    return res


def peak_figure(p: dict[str, Any], prec: str) -> str:
    """A peak as printed: its GFLOP/s, or "not measured" with how briefly it was timed."""
    if not p.get(f"{prec}_measured", True):  # results written before the flag existed: as they were
        return f"not measured (timed {p[f'{prec}_seconds'] * 1e3:.2f} ms)"
    return f"{p[f'{prec}_gflops']:.0f} GFLOP/s"


def mfu_figure(r: dict[str, Any]) -> str:
    """A row's MFU as printed: a percentage only where `mark_mfu` found it measured."""
    return f"{r['mfu'] * 100:.1f}%" if r.get("mfu_measured", r.get("mfu") is not None) else "not measured"


def table(res: dict[str, Any]) -> list[tuple[str, str]]:
    """(label, figure) rows for printing."""
    rows = [("load average (start / end)", f"{res['machine']['load_average'][0]:.2f} / "
             f"{res['machine']['load_average_end'][0]:.2f} on {res['machine']['cores']} cores")]
    for d, p in res["peak"].items():
        rows.append((f"peak {d} fp32 / bf16 (matmul {p['n']})", " / ".join(peak_figure(p, prec)
                                                                             for prec in ("fp32", "bf16"))))
    for r in res["learner"]:
        name = f"learner {r['model']} {'REFERENCE fp32' if r['reference'] else r['precision']} {r['device']}"
        extra = f", x{r['speedup_vs_reference']:.2f} vs ref" if "speedup_vs_reference" in r else ""
        if r.get("downsample", 1) > 1:
            name += f" (crop pooled {r['downsample']}x{r['downsample']})"
            extra += f", x{r['speedup_vs_full_crop']:.2f} vs the full crop"
        rows.append((name, f"{r['updates_per_s']:.3f} upd/s, {r['samples_per_s']:.1f} samples/s, "
                           f"MFU {mfu_figure(r)}{extra}"))
    for d in res["decision"]:
        rows.append((f"decision latency {d['precision']}, {d['threads']} thread(s)",
                     f"{d['median_ms']:.1f} ms median"))
    for c in res["collect"]:
        rows.append((f"collect {c['workers']} worker(s), {c['threads_per_worker']} thread(s)"
                     + (" omp passive" if c["omp_passive"] else ""), f"{c['steps_per_s']:.2f} steps/s"))
    w, r = res["logs"]["write"], res["logs"]["read"]
    rows.append(("MCAP write / read", f"{w['mb_per_s']:.0f} / {r['mb_per_s']:.0f} MB/s raw "
                 f"({w['file_mb'] / w['steps']:.2f} MB per step on disk)"))
    rp = res["replay"]
    rows.append(("replay sampling s+s' / s / s' (float input)",
                 f"{rp['samples_per_s']:.0f} / {rp['s_rows_per_s']:.0f} / {rp['s_next_rows_per_s']:.0f} rows/s"))
    rows.append(("peak RSS, learn day", f"{res['memory']['peak_rss_mb']:.0f} MB ({res['memory']['shortened']})"))
    p = res["projection"]
    rows.append((f"paper learn day ({p['precision']}), projected", f"{p['learn_day_s'] / 60:.1f} min "
                 f"(updates {p['learn_day_updates_s'] / 60:.1f}, targets of {p['learn_day_distinct_rows']:.0f} "
                 f"rows {p['learn_day_targets_s'] / 60:.1f})"))
    if "learn_day" in res:
        ld = res["learn_day"]
        rows.append((f"paper learn day ({ld['precision']}), measured",
                     f"{ld['seconds'] / 60:.1f} min ({ld['updates']} updates, {ld['experiences']} experiences, "
                     f"{ld['target_rows_evaluated']} target rows, peak {ld['peak_rss_mb']:.0f} MB)"))
    rows.append((f"paper collect day (2009 steps, {p['collect_workers']} workers)",
                 f"{p['collect_day_2009_s'] / 60:.1f} min"))
    rows.append(("paper campaign projected" + (" (measured learn day)" if p["learn_day_measured"] else ""),
                 f"{p['total_h']:.2f} h"))
    return rows
