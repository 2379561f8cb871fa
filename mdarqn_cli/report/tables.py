"""The report's tables, as plain rows of text cells (paper sections V-D and VI, Table I).

A table is built from run records only; the page writer turns it into HTML and Markdown. Cells read
`pending` / `in progress` for stages not done and `n/a` for an undefined figure (a ratio of zero cases).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from mdarqn_cli.constants import ACTION_LEGEND
from mdarqn_cli.constants import ACTION_LETTERS as LETTERS
from mdarqn_cli.evaluation.metrics import OFFER_TPR
from mdarqn_cli.report.paper import PAPER_TABLE1, TABLE1_METRICS, TABLE1_ROWS, real_robot_day
from mdarqn_cli.report.rundata import DayRecord, RunData

NA = "n/a"
ACTION_LETTERS = "/".join(LETTERS)  # W/L/H/S, the paper's letters


@dataclass
class Table:
    """A titled table of text cells; `row(key)` finds a row by its first cell."""

    title: str
    columns: list[str]
    rows: list[list[str]]
    note: str = ""
    groups: list[tuple[str, int]] = field(default_factory=list)  # header row above: (label, columns spanned)

    def row(self, key: str) -> dict[str, str]:
        for r in self.rows:
            if r[0] == key:
                return dict(zip(self.columns, r, strict=True))
        raise KeyError(key)

    def column(self, name: str) -> list[str]:
        i = self.columns.index(name)
        return [r[i] for r in self.rows]


def fmt(x: float | int | None, digits: int = 3) -> str:
    """A number for a cell: ints as they are, floats to `digits` places, None as n/a."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return NA
    if isinstance(x, bool):
        return str(x)
    if isinstance(x, int):
        return str(x)
    return f"{x:.{digits}f}"


def fmt_paper(x: float | None) -> str:
    """A figure the paper prints, with no digits it does not have (0.74, 0.0315), None as n/a."""
    return NA if x is None else f"{x:g}"


def ratio(a: int, b: int) -> float | None:
    return a / b if b else None


def day_state(rec: DayRecord) -> str:
    """One word for a day: done, pending, or the stage in progress / the next stage to run."""
    states = rec.states
    if all(s == "done" for s in states.values()):
        return "done"
    if all(s == "pending" for s in states.values()):
        return "pending"
    failed = [k for k, s in states.items() if s == "failed"]
    if failed:
        return f"failed ({failed[0]})"
    busy = [k for k, s in states.items() if s == "in progress"]
    if busy:
        return f"in progress ({busy[0]})"
    nxt = next(k for k, s in states.items() if s != "done")
    return f"next: {nxt}"


# ------------------------------------------------------------------------------------ one campaign

def collection_table(run: RunData) -> Table:
    """Per day of collection: steps, action counts, handshake outcomes, exploration; the real robot beside."""
    cols = ["Day", "Steps", ACTION_LETTERS, "HS success/failure", "HS success ratio", "Exploration rate",
            "Hand in view: steps/offered/taken", "Robot steps", f"Robot {ACTION_LETTERS}", "Robot HS success/failure",
            "Robot HS success ratio"]
    rows = []
    steps, acts, succ, fail, greedy, collected = 0, [0, 0, 0, 0], 0, 0, 0.0, []
    hands, hands_days = [0, 0, 0], 0
    for rec in run.days:
        c = rec.collect
        if c is None:
            rows.append([str(rec.day), *[rec.states["collect"]] * 6, *_robot_cells([rec.day])])
            continue
        n, a = int(c.get("steps", 0)), [int(x) for x in c.get("actions", [0, 0, 0, 0])]
        s, f = int(c.get("handshake_success", 0)), int(c.get("handshake_failure", 0))
        hv = c.get("hands_in_view")
        rows.append([str(rec.day), str(n), "/".join(map(str, a)), f"{s}/{f}", fmt(rec.collect_ratio),
                     fmt(rec.exploration_rate), _hands_cell(hv), *_robot_cells([rec.day])])
        if hv is not None:
            hands = [x + int(hv[k]) for x, k in zip(hands, HANDS_KEYS, strict=True)]
            hands_days += 1
        steps, succ, fail = steps + n, succ + s, fail + f
        acts = [x + y for x, y in zip(acts, a, strict=True)]
        greedy += float(c.get("greedy_share", 0.0)) * n
        collected.append(rec.day)
    rows.append(["all", str(steps), "/".join(map(str, acts)), f"{succ}/{fail}", fmt(ratio(succ, succ + fail)),
                 fmt(1 - greedy / steps if steps else None),
                 _hands_cell(dict(zip(HANDS_KEYS, hands, strict=True)) if hands_days else None),
                 *_robot_cells(collected)])
    note = (f"{ACTION_LETTERS} = steps of each action: {ACTION_LEGEND}; HS = handshakes; success ratio = successful "
            "/ (successful + failed); exploration rate = share of non-greedy (epsilon) steps; hand in view = "
            "the steps labelled \"hand held out\" (a hand the crop shows: the only states where a handshake is "
            "right), at how many of them a hand was offered and at how many it was taken: the successes a "
            "learner can tell a ready person from (n/a: the log holds no labels). Real robot = "
            "the same day of the paper's 14-day campaign (the authors' released histories); the row `all` "
            "sums, on both sides, the days this campaign has collected.")
    return Table("Collection per day: simulation vs the real robot", cols, rows, note,
                 groups=[("", 1), ("This campaign (simulation)", 6), ("Real robot (paper)", 4)])


#: The fields of collect's `hands_in_view` summary, in the table's order.
HANDS_KEYS = ("steps", "offered", "taken")


def _hands_cell(hv: dict | None) -> str:
    """"steps/offered/taken" of a `hands_in_view` summary, n/a without one."""
    return "n/a" if hv is None else "/".join(str(int(hv[k])) for k in HANDS_KEYS)


def _robot_cells(days: list[int]) -> list[str]:
    """The real robot's steps, actions, handshake outcomes and success ratio summed over `days`."""
    real = [r for d in days if (r := real_robot_day(d)) is not None]
    if days and not real:
        return [NA] * 4
    acts = [sum(r.actions[a] for r in real) for a in range(4)]
    s, f = sum(r.handshake_success for r in real), sum(r.handshake_failure for r in real)
    return [str(sum(r.steps for r in real)), "/".join(map(str, acts)), f"{s}/{f}", fmt(ratio(s, s + f))]


def learning_table(run: RunData) -> Table:
    """Per day: what the memory held (rows, experiences, handshakes, draws per row), and per stream the TD loss
    and mean max-Q (day means over the learn stage's updates)."""
    cols = ["Day", "Updates", "Memory rows", "Experiences", "Handshakes in memory (ok/failed)", "Draws per row"]
    for m in run.streams:
        cols += [f"{m} TD loss", f"{m} mean max-Q"]
    weighted = any((rec.learn_counts or {}).get(f"{m}_fusion_weight") is not None
                   for rec in run.days for m in run.streams)
    if weighted:  # agent.fusion_weights: handshake_auc
        cols += [f"{m} fusion weight (AUC)" for m in run.streams]
    rows = []
    for rec in run.days:
        if rec.learn is None and rec.states["learn"] != "done":
            rows.append([str(rec.day), rec.states["learn"], *[""] * (len(cols) - 2)])
            continue
        counts = rec.learn_counts or {}
        ok, failed = counts.get("memory_handshakes_ok"), counts.get("memory_handshakes_failed")
        row = [str(rec.day), fmt(counts.get("updates")), fmt(counts.get("experiences")),
               fmt(counts.get("memory_experiences")), NA if ok is None else f"{ok}/{failed}",
               fmt(counts.get("draws_per_row"), 2)]
        for m in run.streams:
            v = (rec.learn or {}).get(m, {})
            row += [fmt(v.get("td_loss"), 4), fmt(v.get("mean_max_q"), 4)]
        if weighted:
            row += [f"{fmt(counts.get(f'{m}_fusion_weight'))} ({fmt(counts.get(f'{m}_fusion_auc'))})"
                    for m in run.streams]
        rows.append(row)
    note = ("Memory rows: the (experience, augmented variant) rows the day's minibatches are drawn from; "
            "handshakes in memory: successful (+1) and failed ones among its experiences, the only targets that "
            "tell a ready person from anyone else; draws per row: updates x minibatch / memory rows, how often "
            "the day revisits each row (a few successes revisited many times are memorised, not learnt; README "
            "\"Does the agent learn?\"). TD loss: the Huber loss of eq. (1) with delta 1, mean per update over "
            "the day; mean max-Q: max_a Q(s, a) of the online network, mean over the day's minibatches.")
    if weighted:
        note += (" Fusion weight (agent.fusion_weights: handshake_auc, a named deviation): max(0, 2 AUC - 1), the "
                 "AUC of the stream's Q(s, handshake) over the memory's taken against refused handshakes at the end "
                 "of the day; the next day acts on the weighted fusion.")
    return Table("Learning per day", cols, rows, note)


def per_evaluated_day(run: RunData, n_cols: int, cells: Callable[[dict[str, Any]], list[str]]) -> list[list[str]]:
    """One row per day: the day, then `cells(evaluate/metrics.json)`, or the evaluate stage's state (pending, in
    progress, ...) where it is not done."""
    return [[str(rec.day), *cells(rec.evaluate)] if rec.evaluate is not None
            else [str(rec.day), rec.states["evaluate"], *[""] * (n_cols - 2)] for rec in run.days]


def evaluation_table(run: RunData) -> Table:
    """Per day: Table I metrics of the fused greedy action (and each stream), and the live handshake ratio."""
    cols = ["Day", "Accuracy", "TPR", "FPR"] + [f"{m} accuracy" for m in run.streams] + [
        "Handshake ratio", "Handshakes (success/attempts)"]

    def cells(ev: dict[str, Any]) -> list[str]:
        fused, live = ev.get("test", {}).get("fused", {}), ev.get("live", {})
        return [fmt(fused.get("accuracy")), fmt(fused.get("tpr")), fmt(fused.get("fpr")),
                *[fmt(ev.get("test", {}).get(m, {}).get("accuracy")) for m in run.streams],
                fmt(live.get("handshake_ratio")),
                f"{live.get('handshake_success', 0)}/{live.get('handshake_attempts', 0)}"]

    rows = per_evaluated_day(run, len(cols), cells)
    note = ("On the held-out test set with the oracle's labels (paper VI): accuracy = share of steps whose "
            "greedy fused action is socially acceptable; TPR = handshake chosen / steps where handshake is "
            "acceptable; FPR = handshake chosen / steps where it is not. Handshake ratio = successful / "
            "attempted handshakes of the greedy policy acting live in held-out scenes.")
    return Table("Evaluation per day", cols, rows, note)


def ranking_table(run: RunData) -> Table:
    """Per day and stream (and fused): how well the handshake values rank the test steps where a handshake is
    acceptable, whether or not the greedy policy offers a hand (`evaluation.metrics.handshake_ranking`)."""
    names = [*run.streams, "fused"] if len(run.streams) > 1 else list(run.streams)
    keys = ("auc", "margin_acceptable", "margin_other", "offer_precision")
    cols = ["Day"] + [f"{m} {c}" for m in names
                      for c in ("AUC", "margin (acceptable)", "margin (other)", f"precision at TPR {OFFER_TPR:g}")]

    def cells(ev: dict[str, Any]) -> list[str]:
        ranks = [(ev.get("test", {}).get(m) or {}).get("handshake_ranking") or {} for m in names]
        return [fmt(rk.get(k)) for rk in ranks for k in keys]

    rows = per_evaluated_day(run, len(cols), cells)
    note = ("AUC: the probability that a random test step where a handshake is acceptable has a larger margin "
            "Q(s, S) - max of the other Q-values than a random step where it is not (0.5: blind to the cue; 1: "
            "perfectly ranked); margins: their medians over the two kinds of steps. The greedy action is the "
            "handshake exactly where the margin is above 0, so an AUC well above 0.5 with margins all below 0 "
            "is a cue learnt but not acted on (TPR 0): the failure penalty sets that threshold. Precision at TPR "
            "0.5: the share of ready steps among those whose margin reaches that of the median ready step, i.e. "
            "how right its hands would be were the threshold moved to offer one at half the ready steps; below the "
            "share at which a handshake pays (the summary names it), keeping the hand back is right for what the "
            "stream sees. The fused column "
            "ranks the fused values: the sum fusion maps each stream's lowest action to about 0, so while S is "
            "the lowest value of both streams the fused margin compares only wait, look and wave and its AUC says "
            "nothing of the cue (it can fall below 0.5); read the streams'. n/a: evaluated before this was "
            "recorded, or one kind of step is absent.")
    return Table("Handshake ranking per day", cols, rows, note)


def gesture_table(run: RunData) -> Table:
    """Per day and stream: whether the look and wave values lead waiting's where the gesture is right, against
    where only waiting is (`evaluation.metrics.gesture_ranking`): the gesture labels' counterpart of
    `ranking_table`."""
    cols = ["Day"] + [f"{m} {g} {c}" for m in run.streams for g in ("look", "wave")
                      for c in ("AUC", "lead (right / only wait)", "lead spread")]

    def cells(ev: dict[str, Any]) -> list[str]:
        out = []
        for m in run.streams:
            rk = (ev.get("test", {}).get(m) or {}).get("gesture_ranking") or {}
            for g in ("look", "wave"):
                r = rk.get(g) or {}
                out += [fmt(r.get("auc")), f"{fmt(r.get('lead_acceptable'))} / {fmt(r.get('lead_wait_only'))}",
                        fmt(r.get("lead_spread"))]
        return out

    rows = per_evaluated_day(run, len(cols), cells)
    note = ("Lead: Q(s, gesture) - Q(s, wait) of the stream's step-8 values, its median over the test steps where "
            "the gesture is acceptable and over those where only waiting is; AUC: the chance that a random step "
            "of the first kind has a larger lead than one of the second (0.5: the values cannot tell a person to "
            "greet from nobody to engage); spread: the lead's standard deviation over all test steps. A spread "
            "far below the leads' medians is a stream whose look and wave values are waiting's shifted by a "
            "constant at every step (less a gesture cost, say): whatever order its tiny variations give the AUC, "
            "the greedy choice among wait, look and wave is that constant's sign everywhere, and it has learnt "
            "nothing of what a gesture earns. n/a: evaluated before this was recorded.")
    return Table("Gesture ranking per day", cols, rows, note)


def _sim_rules_by_label() -> dict[str, str]:
    """The simulated world's oracle rules (envs/sim/task.py, the paper's Fig. 3 cases) behind each label key."""
    from mdarqn_cli.envs.sim.task import RULE_NAMES, RULES
    from mdarqn_cli.evaluation.metrics import label_key

    out: dict[str, list[str]] = {}
    for r, rule in RULES.items():
        out.setdefault(label_key(rule["acceptable"], rule["best"]), []).append(f"{r} {RULE_NAMES[r]}")
    return {k: ", ".join(v) for k, v in out.items()}


def most_chosen(label: dict[str, Any]) -> tuple[int, float]:
    """The action chosen most on one label's steps (`evaluation.metrics.per_label`) and its share of them."""
    counts = label["actions"]
    top = max(range(len(counts)), key=lambda a: counts[a])
    return top, counts[top] / label["steps"]


def label_table(run: RunData) -> Table:
    """Per evaluated day: the fused greedy policy's accuracy on each kind of test label, and the action it chose
    most there (`evaluation.metrics.per_label`): which labels hold the day's accuracy down."""
    keys: dict[str, int] = {}
    for rec in run.days:
        for k, v in (((rec.evaluate or {}).get("test") or {}).get("fused") or {}).get("per_label", {}).items():
            keys.setdefault(k, v["steps"])
    order = sorted(keys, key=lambda k: (not k.startswith("S"), -keys[k]))
    cols = ["Day"] + [f"{k} ({keys[k]} steps)" for k in order]

    def cells(ev: dict[str, Any]) -> list[str]:
        labels = (ev.get("test", {}).get("fused") or {}).get("per_label") or {}
        out = []
        for k in order:
            v = labels.get(k)
            if not v:
                out.append(NA)
                continue
            top, share = most_chosen(v)
            out.append(f"{fmt(v['accuracy'])}, {LETTERS[top]} {100 * share:.0f} %")
        return out

    rows = per_evaluated_day(run, len(cols), cells)
    rules = _sim_rules_by_label()
    known = "; ".join(f"{k}: {rules[k]}" for k in order if k in rules)
    note = ("Labels: the acceptable actions, a colon, the best one (W wait, L look, H wave, S handshake). Each "
            "cell: the share of that label's test steps whose greedy fused action is acceptable, then the action "
            "chosen most there and its share. A label right at a constant action's rate while another is right "
            "nowhere is a cue not learnt." + (f" The simulated world's rules behind them: {known}." if known else "")
            + " n/a: evaluated before this was recorded.")
    return Table("Accuracy per label", cols, rows, note)


# ------------------------------------------------------------------------------------ a sweep

@dataclass
class Variant:
    """A Table I row: members that differ only by seed."""

    base: str  # MDARQN(Aug) / MDARQN / MDQN
    qualifiers: list[str] = field(default_factory=list)
    members: list[RunData] = field(default_factory=list)
    penalty: float | None = None

    @property
    def label(self) -> str:
        return self.base + (f" ({', '.join(self.qualifiers)})" if self.qualifiers else "")


def base_label(run: RunData) -> str:
    """Table I's row names: MDARQN(Aug) = mdarqn + augmentation, MDARQN = without, MDQN = the baseline."""
    if run.model == "mdqn":
        return "MDQN"
    return "MDARQN(Aug)" if run.augment else "MDARQN"


def _dims(run: RunData) -> dict[str, Any]:
    return {"augment": run.augment, "attention": run.attention, "streams": tuple(run.streams),
            "penalty": run.failure_penalty}


def _qualifier(dim: str, value: Any) -> str:
    if dim == "augment":
        return "aug" if value else "no aug"
    if dim == "attention":
        return "attention" if value else "no attention"
    if dim == "streams":
        return "+".join(value) if len(value) > 1 else f"{value[0]} only"
    return f"penalty {value:g}" if value is not None else "penalty ?"


def _varying(runs: list[RunData], dims: tuple[str, ...]) -> list[str]:
    """The dimensions that differ among same-named runs (augmentation is in an MDARQN row's name already)."""
    base = base_label(runs[0])
    return [k for k in dims
            if len({_dims(r)[k] for r in runs}) > 1 and not (k == "augment" and base != "MDQN")]


def variants(members: list[RunData]) -> list[Variant]:
    """Group members into Table I rows; a row's name says only what tells it apart from same-named rows."""
    by_base: dict[str, list[RunData]] = {}
    for m in members:
        by_base.setdefault(base_label(m), []).append(m)
    out: list[Variant] = []
    for base, runs in by_base.items():
        varying = _varying(runs, ("augment", "attention", "streams", "penalty"))
        groups: dict[tuple, Variant] = {}
        for r in runs:
            key = tuple(_dims(r)[k] for k in varying)
            quals = [_qualifier(k, x) for k, x in zip(varying, key, strict=True)]
            groups.setdefault(key, Variant(base, quals, penalty=r.failure_penalty)).members.append(r)
        out += groups.values()
    order = {name: i for i, name in enumerate(TABLE1_ROWS)}
    return sorted(out, key=lambda v: (order.get(v.base, 99), v.penalty if v.penalty is not None else -1,
                                      v.qualifiers))


def last_metrics(run: RunData) -> dict[str, float | None] | None:
    """Table I figures of a member's last evaluated day: fused accuracy, TPR, FPR; live handshake ratio."""
    rec = run.last_evaluated()
    if rec is None:
        return None
    fused = rec.evaluate.get("test", {}).get("fused", {})
    live = rec.evaluate.get("live", {})
    return {"day": rec.day, "accuracy": fused.get("accuracy"), "tpr": fused.get("tpr"),
            "fpr": fused.get("fpr"), "handshake_ratio": live.get("handshake_ratio")}


def mean_std(xs: list[float]) -> tuple[float | None, float | None, int]:
    """Mean and sample standard deviation (n - 1 in the denominator; None for n < 2) of the defined values."""
    vals = [float(x) for x in xs if x is not None]
    n = len(vals)
    if not n:
        return None, None, 0
    mu = sum(vals) / n
    sd = math.sqrt(sum((x - mu) ** 2 for x in vals) / (n - 1)) if n > 1 else None
    return mu, sd, n


def fmt_mean_std(xs: list[float | None], n_row: int) -> str:
    mu, sd, n = mean_std([x for x in xs if x is not None])
    if mu is None:
        return NA
    cell = f"{mu:.3f} ± {sd:.3f}" if sd is not None else f"{mu:.3f}"
    return cell + (f" (n={n})" if n != n_row else "")


def paper_values(v: Variant) -> dict[str, float | None]:
    """The paper's row for a variant at the paper's setting (both streams, attention, penalty 0.1)."""
    paper = PAPER_TABLE1.get(v.base)
    extra = [q for q in v.qualifiers if q not in ("gray+depth", "attention", "penalty 0.1", "aug")]
    if paper is None or extra:
        return dict.fromkeys(TABLE1_METRICS)
    return paper


METRIC_NAMES = {"accuracy": "Accuracy", "tpr": "TPR", "fpr": "FPR", "handshake_ratio": "Handshake ratio"}


def table1(members: list[RunData]) -> Table:
    """Table I: per variant, mean ± sample std over seeds of the last evaluated day, beside the paper's."""
    cols = ["Model", "Seeds (n)", "Evaluated day"]
    for k in TABLE1_METRICS:
        cols += [METRIC_NAMES[k], f"{METRIC_NAMES[k]} (paper)"]
    rows = []
    for v in variants(members):
        got = [m for m in (last_metrics(r) for r in v.members) if m is not None]
        if not got:
            continue
        paper = paper_values(v)
        days = sorted({g["day"] for g in got})
        row = [v.label, str(len(got)), str(days[0]) if len(days) == 1 else f"{days[0]}-{days[-1]}"]
        for k in TABLE1_METRICS:
            row += [fmt_mean_std([g[k] for g in got], len(got)), fmt_paper(paper.get(k))]
        rows.append(row)
    note = ("Each member's last evaluated day; mean ± sample standard deviation (n - 1) over seeds, "
            "n = members with an evaluated day. Paper: Table I of Qureshi et al. (ICRA 2017) section VI "
            "(percent there, shares here), at the paper's setting (both streams, attention, penalty 0.1); "
            "n/a where the paper reports none (MDARQN's handshake ratio) or the row differs from its setting.")
    return Table("Table I: our campaigns vs the paper", cols, rows, note)


def ordering(members: list[RunData]) -> str | None:
    """The order of the Table I rows that this sweep found, by accuracy and by the live handshake ratio (mean
    over seeds of the last evaluated day), beside the paper's order of the same rows (issue 11: reported as
    found, whatever it is). None with fewer than two rows."""
    found: list[tuple[str, dict[str, float | None], dict[str, float | None]]] = []
    for v in variants(members):
        got = [m for m in (last_metrics(r) for r in v.members) if m is not None]
        if got:
            found.append((v.label, {k: mean_std([g[k] for g in got])[0] for k in TABLE1_METRICS}, paper_values(v)))
    if len(found) < 2:
        return None

    def chain(pairs: list[tuple[str, float]], digits: int) -> str:
        pairs = sorted(pairs, key=lambda p: -p[1])
        out = f"{pairs[0][0]} {pairs[0][1]:.{digits}f}"
        for (_, a), (name, b) in zip(pairs, pairs[1:], strict=False):
            out += f" {'=' if round(a, digits) == round(b, digits) else '>'} {name} {b:.{digits}f}"
        return out

    parts = []
    for k in ("accuracy", "handshake_ratio"):
        ours = [(label, m[k]) for label, m, _ in found if m[k] is not None]
        theirs = [(label, p[k]) for label, _, p in found if p.get(k) is not None]
        if len(ours) < 2:
            continue
        paper = chain(theirs, 3) if len(theirs) >= 2 else "not comparable for these rows"
        parts.append(f"{METRIC_NAMES[k]}: found {chain(ours, 3)}; the paper {paper}.")
    if not parts:
        return None
    return " ".join(parts) + " Means over seeds: a gap smaller than the table's ± is not an ordering."


def members_table(members: list[RunData]) -> Table:
    """The sweep's members: what they vary, how far they are, and their last evaluated figures."""
    cols = ["Member", "Row", "Model", "Augment", "Attention", "Streams", "Failure penalty", "Seed",
            "Days done", "Last evaluated day", "Accuracy", "TPR", "FPR", "Handshake ratio"]
    rows = []
    for r in members:
        m = last_metrics(r) or {}
        rows.append([r.name, base_label(r), r.model, "on" if r.augment else "off",
                     "on" if r.attention else "off", ",".join(r.streams), fmt(r.failure_penalty, 2),
                     fmt(r.seed), f"{r.days_done()}/{len(r.days)}", fmt(m.get("day")) if m else "pending",
                     *[fmt(m.get(k)) if m else "" for k in TABLE1_METRICS]])
    return Table("Sweep members", cols, rows,
                 "Members are the sweep folder's subfolders holding a campaign.yaml.")


def penalty_groups(members: list[RunData]) -> dict[str, dict[float, list[float]]]:
    """Fig. 5's data: per variant (all but the penalty), failure penalty -> accuracies of its members."""
    out: dict[str, dict[float, list[float]]] = {}
    for r in members:
        m = last_metrics(r)
        if m is None or m["accuracy"] is None or r.failure_penalty is None:
            continue
        varying = _varying([v for v in members if base_label(v) == base_label(r)],
                           ("augment", "attention", "streams"))
        quals = ", ".join(_qualifier(k, _dims(r)[k]) for k in varying)
        label = base_label(r) + (f" ({quals})" if quals else "")
        out.setdefault(label, {}).setdefault(r.failure_penalty, []).append(float(m["accuracy"]))
    return out


def penalty_table(groups: dict[str, dict[float, list[float]]]) -> Table:
    """Fig. 5 as numbers: accuracy (mean ± std, n) per failure penalty and variant."""
    pens = sorted({p for g in groups.values() for p in g})
    cols = ["Model"] + [f"penalty {p:g}" for p in pens]
    rows = []
    for label, g in groups.items():
        row = [label]
        for p in pens:
            xs = g.get(p, [])
            mu, sd, n = mean_std(xs)
            row.append(NA if mu is None else (f"{mu:.3f} ± {sd:.3f} (n={n})" if sd is not None
                                              else f"{mu:.3f} (n={n})"))
        rows.append(row)
    return Table("Fig. 5: test accuracy against the failure penalty", cols, rows,
                 "Reward of a failed handshake = -penalty (paper V-C, Fig. 5); accuracy of the last "
                 "evaluated day.")
