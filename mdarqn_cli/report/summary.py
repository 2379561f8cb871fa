"""Where a campaign stands (DESIGN.md section 6): its last evaluated day beside the baselines on the same
test set (best constant action, always-wait), the world's visible-state ceiling and the paper's Table I row.

    s = campaign_summary(read_run(path))
    summary_line(s)   # `mdarqn campaign status`, `mdarqn demo`
    summary_table(s)  # the first table of the campaign's report page

Nothing is made up: a ceiling the test set stage did not measure reads "not measured", a figure of zero
cases reads n/a.
"""

from __future__ import annotations

import json
from typing import Any

from mdarqn_cli.constants import ACTION_LETTERS, ACTIONS
from mdarqn_cli.evaluation.baselines import test_set_baselines
from mdarqn_cli.evaluation.metrics import OFFER_TPR, break_even_precision
from mdarqn_cli.report.paper import PAPER_TABLE1
from mdarqn_cli.report.rundata import RunData
from mdarqn_cli.report.tables import Table, base_label, fmt, fmt_paper, last_metrics, most_chosen

NOT_MEASURED = "not measured"
METRICS = ("accuracy", "tpr", "fpr", "handshake_ratio")
PAPER_PENALTY = 0.1
#: The paper's replay memory (the 3,750 most recent experiences, DESIGN.md section 4). A smaller one is a scaled-down
#: protocol (quick, smoke); a larger one a named deviation (paper-sim's memory of every experience).
PAPER_REPLAY_CAPACITY = 3750


def _letter(action: str) -> str:
    return f"{ACTION_LETTERS[ACTIONS.index(action)]} {action}"


def paper_setting_differences(run: RunData) -> list[str]:
    """How a campaign departs from the setting of the paper's Table I (both streams, attention, penalty 0.1,
    centred RMSProp, the loss at all 8 steps as the authors' code had it, the target copied once a day): e.g.
    experiments/paper-sim.yaml."""
    out = []
    if run.model == "mdarqn" and not run.attention:
        out.append("no attention")
    if sorted(run.streams) != ["depth", "gray"]:
        out.append(f"{'+'.join(run.streams)} only")
    if run.failure_penalty is not None and abs(run.failure_penalty - PAPER_PENALTY) > 1e-12:
        out.append(f"penalty {run.failure_penalty:g}")
    if run.get("learn.optimizer", "rmsprop") != "rmsprop":
        out.append(f"optimizer {run.get('learn.optimizer')}")
    if run.model == "mdarqn" and run.get("agent.loss_steps", "all") != "all":
        out.append("loss on step 8 only")
    if run.get("augment.enabled", True) and not run.get("augment.mirror", True):
        out.append("augmentation without the mirror")
    if run.get("augment.enabled", True) and run.get("augment.max_shift") is not None:
        out.append(f"crops within {run.get('augment.max_shift')} px of the centre")
    if run.get("learn.target_sync_every", 0):
        out.append(f"target copied every {run.get('learn.target_sync_every')} updates")
    if run.get("learn.replay_capacity", PAPER_REPLAY_CAPACITY) > PAPER_REPLAY_CAPACITY:
        out.append(f"a replay memory of {run.get('learn.replay_capacity'):,} experiences")
    if run.get("learn.n_step", 1) > 1:
        cut = run.get("learn.n_step_cut", "none") == "exploratory"
        out.append(f"{run.get('learn.n_step')}-step returns{' cut at exploration' if cut else ''}")
    if run.get("learn.lr_schedule", "constant") == "cosine":
        out.append("the learning rate annealed to 0 over each day")
    if run.get("learn.gesture_cost", 0):
        out.append(f"gestures cost the learner {run.get('learn.gesture_cost'):g}")
    if run.get("agent.feature_norm", False):
        out.append("trunk features layer-normalised")
    if run.get("agent.input_norm", False):
        out.append("inputs standardised")
    if run.get("agent.downsample", 1) != 1:
        k = run.get("agent.downsample")
        out.append(f"the crop pooled {k}x{k} before a smaller trunk")
    if run.get("agent.dueling", False):
        out.append("a dueling Q head")
    if run.get("agent.weight_average", 0):
        out.append(f"acting with the online weights averaged over {run.get('agent.weight_average'):,} updates")
    if run.get("agent.average_days", 0):
        out.append(f"acting with the mean of the last {run.get('agent.average_days')} day-end online networks")
    if run.get("agent.fusion_weights", "equal") != "equal" and len(run.streams) > 1:
        out.append("streams fused by their handshake AUC")
    if run.get("policy.exploration", "uniform") == "cyclic":
        out.append("exploring wait, look, wave, handshake in turn")
    elif run.get("policy.exploration", "uniform") == "shuffled":
        out.append("exploring the four actions in turns of a shuffled order")
    attention, stimulus = run.get("steering.attention", True), run.get("steering.stimulus", True)
    if not attention and not stimulus:
        out.append("a head that never turns")
    elif not attention and run.model == "mdarqn":
        out.append("no attention steering")
    elif not stimulus:
        out.append("no turn towards a stimulus")
    return out


def _ceiling(run: RunData) -> dict[str, float] | None:
    try:
        done = json.loads((run.root / "testset" / "DONE.json").read_text())
    except (OSError, ValueError):
        return None
    c = (done.get("metrics") or {}).get("ceiling")
    return c if isinstance(c, dict) else None


def _ceiling_text(c: dict[str, Any]) -> str:
    """The ceiling's accuracy, and beside it the same with the reward's ties at random where the test set measured
    it: "0.960 (0.788 with the reward's ties at random)"."""
    ties = (c.get("reward_ties") or {}).get("accuracy")
    return fmt(c.get("accuracy")) + (f" ({fmt(ties)} with the reward's ties at random)" if ties is not None else "")


def campaign_summary(run: RunData) -> dict[str, Any]:
    """The campaign's headline figures and their reference points, as one plain mapping."""
    base = test_set_baselines(run.root / "testset" / "testset.mcap")
    model = base_label(run)
    return {"ours": last_metrics(run), "baselines": base, "ceiling": _ceiling(run),
            "paper": {"model": model, **PAPER_TABLE1.get(model, dict.fromkeys(METRICS)),
                      "differs": paper_setting_differences(run)}}


def _four(m: dict[str, Any] | None, fmt_one=fmt) -> str:
    if m is None:
        return NOT_MEASURED
    return (f"accuracy {fmt_one(m.get('accuracy'))}, TPR {fmt_one(m.get('tpr'))}, FPR {fmt_one(m.get('fpr'))}"
            + (f", hs ratio {fmt_one(m.get('handshake_ratio'))}" if "handshake_ratio" in m else ""))


def summary_line(s: dict[str, Any]) -> str:
    """One line: ours | best constant | always-wait | ceiling | paper."""
    ours = s["ours"]
    parts = [f"day {ours['day']}: {_four(ours)}" if ours else "no evaluated day yet"]
    b = s["baselines"]
    if b is None:
        parts.append("baselines: no test set yet")
    else:
        best = b["best_constant"]
        parts += [f"best constant ({_letter(best['action'])}) accuracy {fmt(best['accuracy'])}",
                  f"always-wait accuracy {fmt(b['always_wait']['accuracy'])}"]
    c = s["ceiling"]
    parts.append(f"ceiling accuracy {_ceiling_text(c)}" if c else f"ceiling {NOT_MEASURED}")
    p = s["paper"]
    differs = f" (paper setting; this campaign: {', '.join(p['differs'])})" if p["differs"] else ""
    parts.append(f"paper {p['model']}: {_four(p, fmt_paper)}{differs}")
    return " | ".join(parts)


def sweep_baselines(runs: list[RunData]) -> str | None:
    """One sentence of the reference points beside a sweep's Table I: the best constant action, always-wait and
    the ceiling on the members' test sets (members sharing figures are named together; None without test sets)."""
    seen: dict[str, list[str]] = {}
    for run in runs:
        s = campaign_summary(run)
        b, c = s["baselines"], s["ceiling"]
        if b is None:
            continue
        best = b["best_constant"]
        ceiling = _ceiling_text(c) if c else NOT_MEASURED
        text = (f"best constant ({_letter(best['action'])}) {fmt(best['accuracy'])}, always-wait "
                f"{fmt(b['always_wait']['accuracy'])}, ceiling {ceiling}")
        seen.setdefault(text, []).append(run.name)
    if not seen:
        return None
    if len(seen) == 1:
        return f"Accuracy on the members' test set: {next(iter(seen))}."
    return "Accuracy on the members' test sets: " + "; ".join(f"{t} ({', '.join(n)})" for t, n in seen.items()) + "."


#: Issue 11's bar for "it learned": the last evaluated day beats the test set's best constant action by this much
#: accuracy, and day 1 by `LEARNED_OVER_DAY_1`.
LEARNED_MARGIN = 0.1
LEARNED_OVER_DAY_1 = 0.05


def learning_verdict(run: RunData, base: dict[str, Any] | None) -> str | None:
    """One sentence for a newcomer: did this campaign learn? The evaluated days' fused accuracy on the test set
    against its best constant action (`base`: `campaign_summary(run)["baselines"]`) and against day 1 (issue 11's
    bar), and on how many days the greedy policy was one action (over 95 % of test steps). None before a test set
    and an evaluated day exist."""
    days = [(rec.day, rec.evaluate["test"]["fused"]) for rec in run.days
            if rec.evaluate and (rec.evaluate.get("test") or {}).get("fused")]
    if not days or base is None:
        return None
    best = base["best_constant"]
    (first_day, first), (last_day, last) = days[0], days[-1]
    over_best = last["accuracy"] - best["accuracy"]
    over_first = last["accuracy"] - first["accuracy"]
    one_action = sum(1 for _, f in days if f.get("actions") and max(f["actions"]) > 0.95 * sum(f["actions"]))
    against = (f"day {last_day}'s accuracy {fmt(last['accuracy'])} is {over_best:+.3f} against the best constant "
               f"action ({_letter(best['action'])}, {fmt(best['accuracy'])})")
    if len(days) > 1:
        against += f" and {over_first:+.3f} against day {first_day}"
    if over_best >= LEARNED_MARGIN and (len(days) == 1 or over_first >= LEARNED_OVER_DAY_1):
        return f"Learned: {against}."
    same = len({round(f["accuracy"], 6) for _, f in days}) == 1
    detail = [f"the same accuracy on all {len(days)} evaluated days"] if same and len(days) > 1 else []
    if one_action:
        detail.append(f"one greedy action on {one_action} of {len(days)} days")
    cue = handshake_cue(run)
    if cue:
        detail.append(cue)
    gestures = gesture_cue(run)
    if gestures:
        detail.append(gestures)
    veto = fusion_veto(run)
    if veto:
        detail.append(veto)
    weakest = weakest_label(run)
    if weakest:
        detail.append(weakest)
    blind = reward_blind(run, base)
    if blind:
        detail.append(blind)
    return (f"Not learned at this scale: {against}" + "".join(f"; {d}" for d in detail)
            + f". Learning here means {LEARNED_MARGIN:+.2f} over the best constant action and "
            f"{LEARNED_OVER_DAY_1:+.2f} over day 1; the report's 'Signs of learning' show whether the network "
            "tells its states apart, and `mdarqn env reward-probe` with this campaign's config what a learner that "
            "sees perfectly reaches under its protocol.")


#: A stream's gesture values are "waiting's shifted by a constant" where the lead Q(s, gesture) - Q(s, wait) varies
#: by less than this over the test set (`evaluation.metrics.gesture_ranking`'s lead_spread), for look and for wave: a
#: hundredth of a successful handshake's reward. Fixed before it was measured, not tuned.
CONSTANT_LEAD_SPREAD = 0.01


def gesture_cue(run: RunData) -> str | None:
    """What the streams have learnt of the gesture labels, on the last evaluated day that recorded it: the best
    stream's look AUC (where a look is right against where only waiting is; `evaluation.metrics.gesture_ranking`),
    and which streams' look and wave values are waiting's shifted by a constant at every test step (lead spread below
    `CONSTANT_LEAD_SPREAD`). None when no evaluated day recorded it."""
    for rec in reversed(run.days):
        test = (rec.evaluate or {}).get("test") or {}
        ranks = {m: v["gesture_ranking"] for m, v in test.items() if m != "fused" and v.get("gesture_ranking")}
        if ranks:
            break
    else:
        return None
    looks = {m: r["look"]["auc"] for m, r in ranks.items() if r.get("look", {}).get("auc") is not None}
    parts = []
    if looks:
        m = max(looks, key=looks.get)
        parts.append(f"the gesture labels (the best stream's look AUC, where a look is right against where only "
                     f"waiting is, 0.5 blind): {fmt(looks[m])} ({m}) on day {rec.day}")
    flat = [m for m, r in ranks.items()
            if all((r.get(g) or {}).get("lead_spread") is not None and r[g]["lead_spread"] < CONSTANT_LEAD_SPREAD
                   for g in ("look", "wave"))]
    if flat:
        spreads = ", ".join(f"{m} {fmt(ranks[m]['look']['lead_spread'])} / {fmt(ranks[m]['wave']['lead_spread'])}"
                            for m in flat)
        parts.append(f"on day {rec.day} the look and wave values of the {' and '.join(flat)} stream"
                     f"{'s' if len(flat) > 1 else ''} are waiting's shifted by a constant at every test step (the "
                     f"leads' spread, look / wave: {spreads}), blind to what a gesture earns")
    return "; ".join(parts) or None


def handshake_cue(run: RunData) -> str | None:
    """What the streams have learnt of the handshake cue, policy aside: the best stream's handshake AUC on the
    test set (`evaluation.metrics.handshake_ranking`; 0.5 is blind) on the first and the last day that recorded
    it, and whether its ready-looking steps are still below the greedy threshold (median margin below 0). None
    when no evaluated day recorded it (campaigns evaluated before it was)."""
    seen = []
    for rec in run.days:
        test = (rec.evaluate or {}).get("test") or {}
        aucs = {m: (v.get("handshake_ranking") or {}) for m, v in test.items() if m != "fused"}
        aucs = {m: r for m, r in aucs.items() if r.get("auc") is not None}
        if aucs:
            m = max(aucs, key=lambda k: aucs[k]["auc"])
            seen.append((rec.day, m, aucs[m]))
    if not seen:
        return None
    (d0, m0, r0), (d1, m1, r1) = seen[0], seen[-1]
    text = f"the handshake cue (the best stream's handshake AUC, 0.5 blind): {fmt(r1['auc'])} ({m1}) on day {d1}"
    if d1 != d0:
        text += f" against {fmt(r0['auc'])} ({m0}) on day {d0}"
    below = r1.get("margin_acceptable") is not None and r1["margin_acceptable"] < 0
    if below:
        text += ", below the greedy threshold where a hand is held out (median margin " \
                f"{r1['margin_acceptable']:+.2f})"
    prec = r1.get("offer_precision")
    if prec is not None:
        text += (f"; were it to offer a hand at the {OFFER_TPR:.0%} of ready steps it ranks highest, {fmt(prec)} of "
                 "its offers would meet a ready person")
        need, penalty = handshake_break_even(run)
        if need is not None:
            text += f" (a handshake pays above {fmt(need)} at penalty {penalty:g})"
            if prec < need:
                text += ": for what this stream sees, keeping its hand back is right; the cue is short, not the " \
                        "threshold"
            elif below:
                text += ": sharp enough to pay, so its values, not the cue, hold the hand back"
    return text


def handshake_break_even(run: RunData) -> tuple[float | None, float]:
    """(`evaluation.metrics.break_even_precision` of the campaign's simulated world, its failure penalty): the
    share of offered hands that must meet a ready person for a handshake to pay. (None, penalty) for a recorded
    world, whose handshake outcomes no config states."""
    from mdarqn_cli.config_sim import SimConfig

    penalty = float(run.failure_penalty if run.failure_penalty is not None else PAPER_PENALTY)
    if run.get("env.kind", "sim") != "sim":
        return None, penalty
    p_ready = float(run.get("env.sim.hs_p_ready", SimConfig.hs_p_ready))
    p_other = float(run.get("env.sim.hs_p_other", SimConfig.hs_p_other))
    return break_even_precision(penalty, p_ready, p_other), penalty


def weakest_label(run: RunData) -> str | None:
    """Which kind of label holds the accuracy down (`evaluation.metrics.per_label`): on the last evaluated day that
    recorded it, the label with the most wrong fused choices, its accuracy, and the action chosen most there.
    None when no evaluated day recorded it or no choice was wrong."""
    from mdarqn_cli.evaluation.metrics import label_words

    for rec in reversed(run.days):
        labels = (((rec.evaluate or {}).get("test") or {}).get("fused") or {}).get("per_label")
        if not labels:
            continue
        wrong = {k: round(v["steps"] * (1 - v["accuracy"])) for k, v in labels.items()}
        total = sum(wrong.values())
        if not total:
            return None
        k = max(wrong, key=lambda key: wrong[key])
        v = labels[k]
        top, share = most_chosen(v)
        return (f"most of day {rec.day}'s wrong choices ({wrong[k]} of {total}) are on steps labelled {k}, "
                f"{label_words(k)}: right at {fmt(v['accuracy'])} of its {v['steps']} steps, where it chose "
                f"{ACTIONS[top]} at {100 * share:.0f} %")
    return None


def reward_blind(run: RunData, base: dict[str, Any] | None = None) -> str | None:
    """How many of the last evaluated day's wrong fused choices the reward cannot tell from right ones
    (`evaluation.metrics.tied_choices`): gestures where only waiting is right and the next frames are those after
    waiting, beside the test set's ceiling with those ties at random; and, with `base` (`campaign_summary`'s
    baselines), the day's accuracy on the steps without such a tie against the best constant action's there. None
    when no evaluated day recorded it (test sets made before they were), or none of its wrong choices is one."""
    for rec in reversed(run.days):
        fused = ((rec.evaluate or {}).get("test") or {}).get("fused") or {}
        ties = fused.get("reward_ties")
        if ties is None:
            continue
        wrong = round(fused["steps"] * (1 - fused["accuracy"]))
        if not ties["chosen"]:
            return None
        ceiling = ((_ceiling(run) or {}).get("reward_ties") or {}).get("accuracy")
        text = (f"{ties['chosen']} of day {rec.day}'s {wrong} wrong choices are gestures where only waiting is right "
                "and the next frames are those after waiting, so the reward cannot tell them from waiting"
                + (f" (the ceiling with such ties at random: {fmt(ceiling)})" if ceiling is not None else ""))
        free = (base or {}).get("untied")
        if free and ties.get("untied_accuracy") is not None:
            best = free["best_constant"]
            text += (f"; on the {ties['untied_steps']} test steps without such a tie its accuracy is "
                     f"{fmt(ties['untied_accuracy'])} against {fmt(best['accuracy'])} for the best constant action "
                     f"there ({_letter(best['action'])})")
        return text
    return None


#: `fusion_veto`: a stream alone offers a hand at this share of the test set's handshake-acceptable steps at least,
#: and the fused policy at under half its share.
VETO_TPR = 0.3


def fusion_veto(run: RunData) -> str | None:
    """Whether the fusion throws away a stream's handshakes (DESIGN.md section 4's fusion, issue 11 item 2): on the
    last evaluated day that scored the streams alone, one stream alone offers a hand at `VETO_TPR` or more of the
    handshake-acceptable test steps and the fused greedy policy at under half as many. Names the other stream's
    handshake AUC (0.5 blind), whose low handshake value outweighs it. None otherwise, or for a single stream."""
    for rec in reversed(run.days):
        test = (rec.evaluate or {}).get("test") or {}
        fused = test.get("fused") or {}
        streams = {m: v for m, v in test.items() if m != "fused" and v.get("tpr") is not None}
        if fused.get("tpr") is None or len(streams) < 2:
            continue
        m = max(streams, key=lambda k: streams[k]["tpr"])
        alone = streams[m]
        if alone["tpr"] < VETO_TPR or fused["tpr"] >= 0.5 * alone["tpr"]:
            return None
        others = [f"{o} (handshake AUC {fmt(v['handshake_ranking']['auc'])})"
                  if (v.get("handshake_ranking") or {}).get("auc") is not None else o
                  for o, v in streams.items() if o != m]
        return (f"the fusion vetoes the {m} stream's handshakes: on day {rec.day} it alone offers a hand at "
                f"{fmt(alone['tpr'])} of the ready steps (FPR {fmt(alone.get('fpr'))}), the fused policy at "
                f"{fmt(fused['tpr'])}, outweighed by {', '.join(others)}")
    return None


def reference_accuracies(s: dict[str, Any]) -> dict[str, float]:
    """Accuracy lines for the evaluation figure: the baselines, the ceiling and the paper, where known."""
    out: dict[str, float] = {}
    b, c, p = s["baselines"], s["ceiling"], s["paper"]
    if b is not None:
        out[f"best constant ({_letter(b['best_constant']['action'])})"] = b["best_constant"]["accuracy"]
        out["always wait (W)"] = b["always_wait"]["accuracy"]
    if c and c.get("accuracy") is not None:
        out["the visible-state ceiling"] = float(c["accuracy"])
    if c and (c.get("reward_ties") or {}).get("accuracy") is not None:
        out["the ceiling, the reward's ties at random"] = float(c["reward_ties"]["accuracy"])
    if p.get("accuracy") is not None:
        out[f"the paper ({p['model']})"] = p["accuracy"]
    return out


def summary_table(s: dict[str, Any]) -> Table:
    """The report page's opening table: one row per policy, Table I's four figures each."""
    cols = ["Policy", "Accuracy", "TPR", "FPR", "Handshake ratio"]
    ours = s["ours"]
    rows = [[f"This campaign, day {ours['day']}" if ours else "This campaign",
             *([fmt(ours.get(k)) for k in METRICS] if ours else ["no evaluated day yet"] * 4)]]
    b = s["baselines"]
    if b is None:
        rows += [["Best constant action", *["no test set yet"] * 4], ["Always wait (W)", *["no test set yet"] * 4]]
    else:
        best, wait = b["best_constant"], b["always_wait"]
        rows += [[f"Best constant action ({_letter(best['action'])})",
                  *[fmt(best[k]) for k in METRICS[:3]], NOT_MEASURED],
                 ["Always wait (W)", *[fmt(wait[k]) for k in METRICS[:3]], NOT_MEASURED]]
    c = s["ceiling"]
    rows.append(["Visible-state ceiling of the world",
                 *([fmt(c.get(k)) for k in METRICS[:3]] if c else [NOT_MEASURED] * 3), NOT_MEASURED])
    ties = (c or {}).get("reward_ties")
    if ties:  # the ties are all on steps where only waiting is right: TPR and FPR are the ceiling's
        rows.append(["The ceiling, the reward's ties at random", fmt(ties.get("accuracy")), fmt(c.get("tpr")),
                     fmt(c.get("fpr")), NOT_MEASURED])
    p = s["paper"]
    label = f"Paper, Table I: {p['model']}" + (f" (its setting; this campaign: {', '.join(p['differs'])})"
                                               if p["differs"] else "")
    rows.append([label, *[fmt_paper(p.get(k)) for k in METRICS]])
    steps = f" ({b['steps']} test steps)" if b else ""
    note = ("On this campaign's held-out test set" + steps + ", with the oracle's labels: accuracy = share of "
            "steps whose greedy fused action is acceptable; TPR / FPR = handshake chosen on steps where it is / "
            "is not acceptable; handshake ratio = successful / attempted handshakes acting live. A constant "
            "action is judged on the same labels (its TPR and FPR are 1 for S, 0 otherwise); the ceiling is "
            "the world's visible-state ceiling as the test set stage measured it (DESIGN.md section 5); "
            "'the reward's ties at random' is that ceiling where, at steps where only waiting is right, it chooses "
            "at random among waiting and the gestures whose next frames are those after waiting: those earn the "
            "same reward and lead to the same-looking state, so a learner that bootstraps from frames cannot tell "
            "them apart (README 'Where the accuracy is lost'). "
            "Actions: W wait, L look, H wave, S handshake (the paper's letters). Paper: Qureshi et al. (ICRA "
            "2017) section VI, percent there, shares here.")
    return Table("Where this campaign stands: its last evaluated day beside the baselines and the paper", cols,
                 rows, note)
