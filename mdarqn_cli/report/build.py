"""`report`: a campaign's or a sweep's results as one page (paper sections V-D and VI, Table I, Fig. 3-5).

    report(path, out=None) -> Path of index.html

A campaign directory (it holds campaign.yaml) gets the per-day collection, learning and evaluation
tables and figures, and the last evaluated day's decision panels (Fig. 3/4 style). A sweep directory
(subfolders that are campaigns) gets Table I and, where the failure penalty varies, Fig. 5. Only what
exists is drawn; days and stages not done yet show as pending.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

from mdarqn_cli.constants import ACTIONS
from mdarqn_cli.errors import UserError
from mdarqn_cli.protocol.rundir import STAGES, RunDir
from mdarqn_cli.report import figures, learning
from mdarqn_cli.report.page import Figure, Section, write_page
from mdarqn_cli.report.rundata import RunData, read_run, sweep_member_dirs
from mdarqn_cli.report.summary import (
    campaign_summary,
    learning_verdict,
    reference_accuracies,
    summary_table,
    sweep_baselines,
)
from mdarqn_cli.report.tables import (
    Table,
    collection_table,
    day_state,
    evaluation_table,
    gesture_table,
    label_table,
    learning_table,
    members_table,
    ordering,
    penalty_groups,
    penalty_table,
    ranking_table,
    table1,
    variants,
)

REPORT_DIR = "report"


def report(path: str | Path, out: str | Path | None = None) -> Path:
    """Write the report of a campaign or a sweep into `out` (default PATH/report); returns index.html."""
    p = Path(path)
    if not p.exists():
        raise UserError(f"{path}: no such directory")
    if RunDir(p).exists():
        return report_campaign(p, out)
    if sweep_member_dirs(p):
        return report_sweep(p, out)
    raise UserError(f"{path}: neither a campaign (no campaign.yaml) nor a sweep (no subfolder holds one)")


def _out_dir(root: Path, out: str | Path | None, campaigns: list[Path]) -> Path:
    """Where the page goes; never the run directory itself nor a folder a campaign's stages own."""
    target = Path(out).resolve() if out is not None else root / REPORT_DIR
    for c in campaigns:
        c = c.resolve()
        inside = target == c or c in target.parents
        if inside and not (target == c / REPORT_DIR or c / REPORT_DIR in target.parents):
            raise UserError(f"--out {out}: inside the campaign {c}, whose stages own it; write the report "
                            f"to {c / REPORT_DIR} (the default) or outside the campaign")
    return target


def setting_line(run: RunData) -> str:
    """The campaign's setting in one line; a diagnostic world variant (`env.sim.dressed_alike`) is named, since
    its grey frames are not the default world's."""
    pen = run.failure_penalty
    env = str(run.get("env.kind", "sim"))
    if env == "sim" and run.get("env.sim.dressed_alike", False) is True:
        env += " with everyone dressed alike (env.sim.dressed_alike, a diagnostic world)"
    return (f"model {run.model}, attention {'on' if run.attention else 'off'}, augmentation "
            f"{'on' if run.augment else 'off'}, streams {','.join(run.streams)}, failure penalty "
            f"{pen if pen is not None else '?'}, seed {run.seed}, env {env}")


def progress_table(run: RunData) -> Table:
    """Days x stages: done / in progress / pending, as `campaign status` shows them."""
    rows = [[str(d.day), day_state(d), *[d.states[s] for s in STAGES]] for d in run.days]
    return Table("Days x stages", ["Day", "Day state", *STAGES], rows)


def _correct(panel: dict[str, Any]) -> bool:
    if "correct" in panel:
        return bool(panel["correct"])
    if panel.get("acceptable") is not None:
        return panel.get("chosen") in panel["acceptable"]
    return panel.get("chosen") == panel.get("oracle")


def _action(a: Any) -> str:
    return ACTIONS[a] if isinstance(a, int) and 0 <= a < len(ACTIONS) else "?"


def decision_panels(run: RunData, out: Path) -> tuple[list[Figure], int | None]:
    """Copy the last evaluated day's overlay PNGs beside the page; successful decisions first (Fig. 3, 4)."""
    target = out / "attention"
    if target.exists():
        shutil.rmtree(target)
    rec = run.last_evaluated()
    if rec is None:
        return [], None
    src_dir = run.root / f"day_{rec.day:02d}" / "evaluate"
    panels = []
    for p in rec.evaluate.get("overlays", []) or []:
        src = src_dir / str(p.get("file", ""))
        if not p.get("file") or not src.is_file() or src_dir.resolve() not in src.resolve().parents:
            continue
        target.mkdir(parents=True, exist_ok=True)
        name = f"day_{rec.day:02d}_{src.name}"
        shutil.copyfile(src, target / name)
        q = p.get("q_fused") or []
        qtext = ", ".join(f"{a} {v:.3f}" for a, v in zip(ACTIONS, q, strict=False))
        acc = p.get("acceptable")
        caption = (f"test step {p.get('step', '?')}: chosen {_action(p.get('chosen'))}, oracle "
                   f"{_action(p.get('oracle'))}"
                   + (f" (acceptable: {', '.join(_action(a) for a in acc)})" if acc else "")
                   + (f"; fused Q: {qtext}" if qtext else ""))
        panels.append(Figure(f"attention/{name}", caption, _correct(p)))
    panels.sort(key=lambda f: not f.correct)
    return panels, rec.day


def campaign_sections(run: RunData, out: Path) -> list[Section]:
    summary = campaign_summary(run)
    verdict = learning_verdict(run, summary["baselines"])
    secs = [Section("Summary", [summary_table(summary), *([verdict] if verdict else [])]),
            Section("Progress", [progress_table(run)])]
    coll = Section("Collection (paper V-D): simulation beside the real robot", [collection_table(run)])
    if figures.collection_figure(run, out / "collection.png"):
        coll.blocks.insert(0, Figure("collection.png", "Handshake success ratio per day (simulation vs the "
                                     "real robot's campaign) and the simulated action mix per day."))
    secs.append(coll)
    learn = Section("Learning (DQN, per stream)", [learning_table(run)])
    if figures.learning_figure(run, out / "learning.png"):
        learn.blocks.insert(0, Figure("learning.png", "TD loss and mean max-Q per stream: day means "
                                      "(markers) and every update (thin line)."))
    else:
        learn.blocks.insert(0, "No learn stage done yet.")
    signs = learning.signs_table(run)
    if signs.rows:
        learn.blocks.append(signs)
        if learning.signs_figure(run, out / "learning_signs.png"):
            learn.blocks.append(Figure("learning_signs.png", "Signs of learning per day: Q spread across states "
                                       "over the spread across actions (a blind network is below 0.1), attention "
                                       "entropy against uniform, the share of the LSTM's gates saturated, and "
                                       "each layer's update/weight ratio."))
    secs.append(learn)
    ev = Section("Evaluation (paper VI, Table I metrics per day)",
                 [evaluation_table(run), ranking_table(run), gesture_table(run)])
    labels = label_table(run)
    if len(labels.columns) > 1:  # days evaluated before the accuracy per label was recorded have none
        ev.blocks.append(labels)
    if figures.evaluation_figure(run, out / "evaluation.png", reference_accuracies(summary)):
        ev.blocks.insert(0, Figure("evaluation.png", "Accuracy, TPR and FPR of the greedy fused action on "
                                   "the test set, and the live handshake ratio, per evaluated day; grey "
                                   "lines: the accuracy of the baselines, the ceiling and the paper."))
    else:
        ev.blocks.insert(0, "No evaluate stage done yet.")
    secs.append(ev)
    panels, day = decision_panels(run, out)
    title = "Decisions on the test set (Fig. 3/4 style)" + (f", day {day}" if day else "")
    dec = Section(title)
    if panels:
        heat = ("each panel: first frame | last frame | last frame with the attention heat map (step 8)"
                if run.model != "mdqn" and run.attention else
                "each panel: first frame | last frame | last frame (this network has no attention map)")
        dec.blocks += [f"Successful decisions first, then unsuccessful ones; {heat}. W/L/H/S below each "
                       f"panel are the fused Q-values of W wait, L look, H wave and S handshake (the paper's "
                       f"letters).", panels]
    else:
        dec.blocks.append("No decision panels yet (no evaluated day with overlays).")
    secs.append(dec)
    return secs


def report_campaign(path: str | Path, out: str | Path | None = None) -> Path:
    """The report of one campaign; works on one in progress (pending days show as pending)."""
    run = read_run(path)
    out_dir = _out_dir(run.root, out, [run.root])
    out_dir.mkdir(parents=True, exist_ok=True)
    meta = [setting_line(run), f"{run.days_done()} of {len(run.days)} days done · run directory {run.root}"]
    return write_page(out_dir, f"MDARQN campaign {run.name}", meta, campaign_sections(run, out_dir))


def report_sweep(path: str | Path, out: str | Path | None = None) -> Path:
    """The report of a sweep: Table I beside the paper's and Fig. 5, from the members' frozen configs."""
    root = Path(path).resolve()
    dirs = sweep_member_dirs(root)
    if not dirs:
        raise UserError(f"{path}: not a sweep (no subfolder holds a campaign.yaml)")
    members = [read_run(d) for d in dirs]
    out_dir = _out_dir(root, out, dirs)
    out_dir.mkdir(parents=True, exist_ok=True)
    secs = []
    t1 = table1(members)
    s1 = Section("Table I (paper VI)")
    if t1.rows:
        s1.blocks.append(t1)
        order = ordering(members)
        if order:
            s1.blocks.append(f"Ordering. {order}")
        refs = sweep_baselines(members)
        if refs:
            s1.blocks.append(f"Baselines. {refs}")
        if figures.table1_figure(variants(members), out_dir / "table1.png"):
            s1.blocks.insert(0, Figure("table1.png", "Table I metrics per model: mean over seeds, error bars "
                                       "= sample std; black bars = the paper's values where carried."))
    else:
        s1.blocks.append("No member has an evaluated day yet.")
    secs.append(s1)
    groups = penalty_groups(members)
    if figures.penalty_figure(groups, out_dir / "fig5_penalty.png"):
        secs.append(Section("Fig. 5: accuracy against the failure penalty", [
            Figure("fig5_penalty.png", "Test accuracy (last evaluated day) against the failure penalty; "
                   "mean over seeds, error bars = sample std."), penalty_table(groups)]))
    secs.append(Section("Members", [members_table(members),
                                    "Each member is an ordinary campaign: `mdarqn report SWEEP/MEMBER` "
                                    "gives its per-day report."]))
    done = sum(m.days_done() == len(m.days) for m in members)
    meta = [f"{len(members)} members, {done} finished · sweep directory {root}"]
    return write_page(out_dir, f"MDARQN sweep {root.name}", meta, secs)
