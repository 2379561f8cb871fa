"""`mdarqn env ...`: look at and calibrate the simulated world (issue 3; DESIGN.md section 5)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from mdarqn_cli.cli.common import QuietOption, RichProgress, emit

if TYPE_CHECKING:
    from mdarqn_cli.config import CampaignConfig

app = typer.Typer(help="Look at the simulated world and calibrate it.", no_args_is_help=True)


@app.command("preview")
def preview(
    steps: int = typer.Option(8, "--steps", "-n", metavar="N", help="Decisions to show, one row each."),
    out: Path = typer.Option(..., "--out", "-o", metavar="DIR", help="Directory for preview.png."),
    seed: int = typer.Option(0, "--seed", metavar="SEED", help="World seed (reset(seed=...))."),
) -> None:
    """Write a contact sheet of grey and depth frames with the oracle's labels."""
    from mdarqn_cli.envs.sim.preview import preview as run_preview

    typer.echo(str(run_preview(steps, out, seed)))


def simulated_config(config: str | None, overrides: list[str]) -> CampaignConfig:
    """The campaign config (file or built-in name, or the defaults) with `--set` applied, whose world `env
    calibrate` and `env probe` measure; a UserError if it records no simulated world."""
    from mdarqn_cli.config import resolve
    from mdarqn_cli.errors import UserError

    cfg = resolve(config, overrides=overrides)
    if cfg.env.kind != "sim":
        raise UserError(f"--config: {config} records no simulated world (env.kind is {cfg.env.kind!r})")
    return cfg


@app.command("calibrate")
def calibrate(
    steps: int = typer.Option(2000, "--steps", "-n", metavar="N",
                              help="Decisions per policy and for the label walk, over the held-out seeds."),
    seed: int = typer.Option(0, "--seed", metavar="SEED", help="Which set of held-out world seeds."),
    ceiling_steps: int = typer.Option(400, "--ceiling-steps", metavar="N",
                                      help="Rendered decisions for the ceiling observer (0: skip it)."),
    config: str | None = typer.Option(None, "--config", "-c", metavar="CONFIG",
                                      help="Calibrate the world of this campaign config (file or built-in name) "
                                           "and use its reward.failure_penalty; default: the built-in world and "
                                           "the paper's 0.1."),
    overrides: list[str] = typer.Option([], "--set", metavar="KEY=VALUE",
                                        help="Override a config key, e.g. a world variant: --set "
                                             "env.sim.put_off_steps=8 (repeatable)."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
    quiet: bool = QuietOption,
) -> None:
    """Is the world fair? Fixed policies' handshake ratios, the label mix, the visible-state ceiling (and
    what of it the reward leaves to chance: where only waiting is right but a gesture leaves the next frames
    unchanged, a learner that bootstraps from frames cannot tell them apart), the margin (the ceiling's
    rules on misread cues: are labels knife-edge?) and whether rewards prefer the labels,
    with the oracle playing the later decisions and again with them at random (what day 1's data can show), and
    the failure penalty at which a stream blind to the frames values a handshake as much as waiting (above it,
    such a stream votes against every offered hand), on held-out seeds (targets in brackets; issue 10). With
    --config or --set, of that world variant."""
    from mdarqn_cli.config_sim import SimConfig
    from mdarqn_cli.envs.sim.calibrate import world_report
    from mdarqn_cli.errors import UserError

    if steps < 1 or ceiling_steps < 0:
        raise UserError(f"--steps must be at least 1 and --ceiling-steps at least 0 (got {steps}, {ceiling_steps})")
    cfg = simulated_config(config, overrides)
    world, penalty = SimConfig.from_dict(cfg.env.sim), cfg.reward.failure_penalty
    t0 = time.monotonic()
    with RichProgress(quiet or as_json)("calibrate", total=5) as bar:
        report = world_report(steps, seed=seed, config=world, ceiling_steps=ceiling_steps,
                              failure_penalty=penalty, progress=lambda name: bar.advance(1))
    report["seconds"] = round(time.monotonic() - t0, 1)
    if as_json or quiet:
        emit(report, quiet) if quiet else typer.echo(json.dumps(report, indent=2))
        return
    typer.echo(calibration_table(report))


def _v(x: float | None) -> str:
    """Three decimals; a value that rounds to zero prints as 0.000, whatever its sign (a sum of +-1e-18)."""
    return "not measured" if x is None else f"{x:.3f}" if round(x, 3) != 0 else "0.000"


def calibration_table(r: dict) -> str:
    """The report of `env calibrate` as a table that fits 80 columns."""
    lines = [f"{'policy':<18}{'steps':>7}{'attempts':>10}{'successes':>11}{'ratio':>8}   target"]
    targets = {"cyclic": "0.15-0.30", "oracle": ">= 0.8", "always_handshake": "far below oracle"}
    for p in ("cyclic", "oracle", "always_handshake"):
        x = r[p]
        lines.append(f"{p:<18}{x['steps']:>7}{x['attempts']:>10}{x['successes']:>11}{x['ratio']:>8.3f}   "
                     f"{targets[p]}")
    lab, c, con = r["labels"], r.get("ceiling"), r["consistency"]
    lines += ["", f"labels (uniform behaviour, {lab['steps']} steps)",
              f"  handshake acceptable  {_v(lab['handshake_acceptable'])}   [0.15-0.35]",
              f"  wait only             {_v(lab['wait_only'])}",
              "  constant accuracy, each <= 0.6:",
              "    " + "  ".join(f"{k} {v:.3f}" for k, v in lab["constant"].items())]
    if c:
        lines += [f"ceiling (segmented picture, {c['steps']} steps)",
                  f"  accuracy {_v(c['accuracy'])} [>= 0.97]  TPR {_v(c['tpr'])}  FPR {_v(c['fpr'])} [<= 0.03]"]
        ties = c.get("reward_ties")
        if ties:
            lines += [f"  only waiting right ({ties['wait_only_states']} states): the next frames are those "
                      "after waiting",
                      f"    after a wave {_v(ties['wave_as_wait'])}, after a look {_v(ties['look_as_wait'])}: "
                      "the same reward, the same target",
                      f"    choosing at random among such ties: accuracy {_v(ties['accuracy'])}"
                      "   [ties left to chance]"]
    else:
        lines += ["ceiling               not measured (--ceiling-steps 0)"]
    if r.get("margin"):
        mg = r["margin"]
        lines += [f"margin (the rules on misread cues, {mg['steps']} steps)",
                  "  " + "  ".join(f"{k} error {_v(v['accuracy'])}" for k, v in mg.items() if k != "steps")
                  + "   [near 1: no knife-edge labels]"]
    lines += [f"consistency ({con['horizon']}-step returns, {con['look_wave_states']} look/wave states)",
              f"  handshake reward where labelled  {_v(con['handshake_reward_when_labelled'])}   [>= 0.6]",
              f"  handshake reward otherwise       {_v(con['handshake_reward_otherwise'])}   [<= 0]",
              f"  look/wave return gain over wait  {_v(con['look_wave_return_gain'])} "
              f"+- {_v(con.get('look_wave_return_gain_se'))}   [>= 0.05]",
              f"  where waiting is best ({con.get('wait_states', 0)} states), its return gain",
              f"    over waving   {_v(con.get('wait_gain_over_wave'))} +- {_v(con.get('wait_gain_over_wave_se'))}"
              "   [> 0, else a gesture is free]",
              f"    over looking  {_v(con.get('wait_gain_over_look'))} +- {_v(con.get('wait_gain_over_look_se'))}"
              "   [a look is acceptable there]",
              f"  where only waiting is right ({con.get('wait_only_states', 0)} states), its return gain",
              f"    over waving   {_v(con.get('wait_only_gain_over_wave'))} "
              f"+- {_v(con.get('wait_only_gain_over_wave_se'))}   [> 0, else a gesture is free]",
              f"    over looking  {_v(con.get('wait_only_gain_over_look'))} "
              f"+- {_v(con.get('wait_only_gain_over_look_se'))}   [> 0, else a gesture is free]"]
    uni = con.get("uniform_behaviour")
    if uni:
        lines += ["  the same, the robot's later actions at random (what day 1's returns show)",
                  f"    look/wave over wait  {_v(uni['look_wave_return_gain'])} "
                  f"+- {_v(uni['look_wave_return_gain_se'])}",
                  f"    only waiting right: over waving {_v(uni['wait_only_gain_over_wave'])} "
                  f"+- {_v(uni['wait_only_gain_over_wave_se'])}, over looking {_v(uni['wait_only_gain_over_look'])} "
                  f"+- {_v(uni['wait_only_gain_over_look_se'])}"]
    bh = con.get("blind_handshake")
    if bh and bh["success"] is not None:
        ind = bh["indifference_penalty"]
        pen = "none (every hand is taken)" if ind is None else f"{ind:.3f}"
        lines += [f"  a hand offered at random succeeds {_v(bh['success'])} (mean reward {_v(bh['reward'])}):",
                  f"    a stream blind to the frames values it as waiting at penalty {pen}"]
    lines += [f"{r.get('seconds', 0):.0f} s"]
    return "\n".join(lines)


def world_text(deviations: dict) -> str:
    """A probed world in words: the built-in one, or the env.sim keys that differ from it."""
    if not deviations:
        return "the built-in world"
    return "a variant, " + ", ".join(f"env.sim.{k}={json.dumps(v)}" for k, v in sorted(deviations.items()))


@app.command("probe")
def probe(
    steps: int | None = typer.Option(None, "--steps", "-n", metavar="N", show_default="9600",
                                     help="Training steps gathered (rendered) on training seeds (0.28 MB of "
                                          "memory each at --downsample 3, 0.94 MB at 1)."),
    test_steps: int = typer.Option(600, "--test-steps", metavar="N", help="Test steps gathered on held-out seeds."),
    epochs: int | None = typer.Option(None, "--epochs", metavar="N", show_default="6",
                                      help="Passes over the training steps per stream."),
    seed: int = typer.Option(0, "--seed", metavar="SEED",
                             help="Which training and held-out seeds, and the networks' seed."),
    lr: float = typer.Option(3e-4, "--lr", metavar="LR",
                             help="Adam's learning rate: where a cosine starts its decay, after any --warmup."),
    schedule: str = typer.Option("constant", "--schedule", metavar="cosine|constant",
                                 help="The learning rate over the updates: decayed to 0 along half a cosine, or "
                                      "held at --lr."),
    warmup: int = typer.Option(0, "--warmup", metavar="N",
                               help="Ramp the learning rate up linearly over the first N updates (0: none)."),
    shift: int = typer.Option(0, "--shift", metavar="PX",
                              help="Move each training sample by a random offset of up to PX pixels (0-40; edges "
                                   "replicated), the shift the campaign's random crops give. 0: centre crops only."),
    target: str | None = typer.Option(None, "--target", metavar="best|acceptable", show_default="acceptable",
                                      help="What the streams learn: any acceptable action (-log P(acceptable), what "
                                           "accuracy scores), or the oracle's best one (cross-entropy, the issue's "
                                           "first probe)."),
    input_norm: bool | None = typer.Option(None, "--input-norm/--no-input-norm", show_default="--input-norm",
                                           help="Train the agent.input_norm variant: each grey frame standardised "
                                                "by its own mean and spread (a named deviation), or the paper's "
                                                "[0, 1] input."),
    model: str = typer.Option("mdarqn", "--model", metavar="mdarqn|mdqn",
                              help="Which stream to train: the paper's MDARQN (trunk, attention, LSTM), or its MDQN "
                                   "baseline (the 8 frames as channels, then fully connected layers)."),
    no_attention: bool = typer.Option(False, "--no-attention",
                                      help="MDARQN without attention (the --no-attention ablation: each glimpse is "
                                           "the mean of the 49 feature vectors). The report's attention entropy "
                                           "(ln 49 = 3.89 is uniform) says how far a trained attention moved."),
    feature_norm: bool = typer.Option(False, "--feature-norm",
                                      help="Train the agent.feature_norm variant of MDARQN: every trunk feature "
                                           "vector layer-normalised before the attention weighs it (a named "
                                           "deviation)."),
    downsample: int | None = typer.Option(None, "--downsample", metavar="K",
                                          show_default="3 for MDARQN, 1 for MDQN",
                                          help="Train the agent.downsample variant of MDARQN: the crop mean-pooled "
                                               "KxK (2 or 3) before a trunk sized for it, an update in about half "
                                               "or 0.3 of the time (a named deviation; 1: the paper's full crop)."),
    hand_weight: float = typer.Option(1.0, "--hand-weight", metavar="W",
                                      help="Weigh each training step where a handshake is acceptable (with --target "
                                           "best: where it is the best action) W times the others in the loss, "
                                           "trading FPR for TPR (1: an unweighted mean)."),
    issue_probe: bool = typer.Option(False, "--issue-probe",
                                     help="The probe as issue 10 first specified it (the defaults before "
                                          "2026-12-23, every earlier probe figure): --steps 2400 --epochs 6 "
                                          "--target best --no-input-norm --downsample 1; any of those options "
                                          "given as well wins."),
    config: str | None = typer.Option(None, "--config", "-c", metavar="CONFIG",
                                      help="Probe the world of this campaign config (file or built-in name); "
                                           "default: the built-in world."),
    overrides: list[str] = typer.Option([], "--set", metavar="KEY=VALUE",
                                        help="Override a config key, e.g. a world variant: --set "
                                             "env.sim.dressed_alike=true (repeatable)."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
    quiet: bool = QuietOption,
) -> None:
    """Can the project's own MDARQN streams learn this world's labels from its frames? Trains them supervised
    on the oracle's acceptable actions (with --target best, on its best one) and scores them on held-out seeds
    beside the best constant action. The check to run before a 14-day campaign (targets: accuracy >= 0.85, TPR
    >= 0.8, FPR <= 0.05, 0.25 above that constant; the report says which are missed). Its defaults took 13
    minutes on 2 cores with bf16 units and 4.2 GB of memory. The pooled crop (four times the worlds in that time),
    the standardised grey frames and the acceptable set are named deviations of the probe, not of any campaign
    (--issue-probe: the probe as first specified; README "The probe's defaults" has both on held-out worlds). It also
    scores each stream on its own training steps: below 0.85 there it underfits (more worlds will not help), far
    above its held-out figure it overfits (more worlds would). With --config or --set, of that world variant (the
    report's "world" names what differs from the built-in world)."""
    from mdarqn_cli.errors import UserError
    from mdarqn_cli.evaluation.probe import (
        MODELS,
        SCHEDULES,
        TARGET_ABOVE_CONSTANT,
        TARGET_ACCURACY,
        TARGET_FPR,
        TARGET_TPR,
        TARGETS,
        probe_options,
    )
    from mdarqn_cli.evaluation.probe import probe as run_probe

    chosen = probe_options(model, issue_probe, train_steps=steps, epochs=epochs, target=target,
                           input_norm=input_norm, downsample=downsample)
    steps, epochs, target = chosen["train_steps"], chosen["epochs"], chosen["target"]
    input_norm, downsample = chosen["input_norm"], chosen["downsample"]
    if target not in TARGETS:
        raise UserError(f"--target must be one of {', '.join(TARGETS)} (got {target!r})")
    if model not in MODELS:
        raise UserError(f"--model must be one of {', '.join(MODELS)} (got {model!r})")
    if model == "mdqn" and no_attention:
        raise UserError("--no-attention is for --model mdarqn: MDQN has no attention")
    if model == "mdqn" and feature_norm:
        raise UserError("--feature-norm is for --model mdarqn: MDQN has no feature vectors to normalise")
    if downsample not in (1, 2, 3):
        raise UserError(f"--downsample must be 1, 2 or 3 (got {downsample})")
    if model == "mdqn" and downsample != 1:
        raise UserError("--downsample is for --model mdarqn: MDQN keeps the authors' full-resolution layers")
    if schedule not in SCHEDULES:
        raise UserError(f"--schedule must be one of {', '.join(SCHEDULES)} (got {schedule!r})")
    if not 0 < lr <= 1:
        raise UserError(f"--lr must be in (0, 1] (got {lr})")
    if warmup < 0:
        raise UserError(f"--warmup must be >= 0 updates (got {warmup})")
    if steps < 32 or test_steps < 1 or epochs < 1:
        raise UserError(f"need --steps >= 32, --test-steps >= 1, --epochs >= 1 (got {steps}, {test_steps}, {epochs})")
    if not 0 <= shift <= 40:
        raise UserError(f"--shift must be 0-40 pixels (got {shift})")
    if not 0 < hand_weight <= 100:
        raise UserError(f"--hand-weight must be in (0, 100] (got {hand_weight})")
    cfg = simulated_config(config, overrides)
    report = run_probe(steps, test_steps, seed=seed, epochs=epochs, lr=lr, schedule=schedule, warmup=warmup,
                       shift=shift, target=target, input_norm=input_norm, model=model, attention=not no_attention,
                       feature_norm=feature_norm, downsample=downsample, hand_weight=hand_weight, sim=cfg.env.sim,
                       progress=RichProgress(quiet or as_json))
    if quiet:
        emit(report, True)
    elif as_json:
        typer.echo(json.dumps(report, indent=2))
    else:
        per = "  ".join(f"{m}: {_v(x['accuracy'])} (W/L/H/S {'/'.join(map(str, x['chosen']))}"
                        + (f", attention entropy {x['attention_entropy']:.3f} of ln 49 = 3.892"
                           if x["attention_entropy"] is not None else "") + ")"
                        for m, x in report["per_stream"].items())
        net = {"mdqn": "MDQN", "mdarqn": "MDARQN" if report["attention"] else "MDARQN without attention"}
        fit = report["train_fit"]
        k = report["downsample"]
        pooled = f", the crop pooled {k}x{k}" if k > 1 else ""
        w = report["hand_weight"]
        weighted = f", hand-out steps weighted {w:g}" if w != 1 else ""
        rules = "\n".join(f"  {r}. {x['cue']:<17} {x['steps']:>5} steps  accuracy {_v(x['accuracy'])}"
                          f"  on training steps {_v(fit['per_rule'][r]['accuracy'])} ({fit['per_rule'][r]['steps']})"
                          for r, x in report["per_rule"].items())
        typer.echo(f"accuracy {_v(report['accuracy'])}  TPR {_v(report['tpr'])}  FPR {_v(report['fpr'])}  "
                   f"best constant {_v(report['best_constant_accuracy'])}  "
                   f"chosen W/L/H/S {'/'.join(map(str, report['chosen']))}\n"
                   f"targets ({TARGET_ACCURACY:g} / {TARGET_TPR:g} / {TARGET_FPR:g}, +{TARGET_ABOVE_CONSTANT:g} over "
                   f"the constant): "
                   f"{'met' if report['targets']['met'] else 'missed: ' + '; '.join(report['targets']['missed'])}\n"
                   f"per stream {per}\nper rule (the oracle's rule that decided the label):\n{rules}\n"
                   f"on {fit['steps']} of its own training steps: accuracy {_v(fit['accuracy'])}  TPR "
                   f"{_v(fit['tpr'])}  FPR {_v(fit['fpr'])} ({fit['verdict']})\n"
                   f"{report['train_steps']} training / {report['test_steps']} held-out steps, "
                   f"{report['updates_per_stream']} updates per {net[report['model']]} stream "
                   f"({report['precision']}, Adam {report['lr']:g} "
                   f"{report['schedule']}, warm-up {report['warmup']}, trained on the "
                   f"{report['target']} action{'s' if report['target'] == 'acceptable' else ''}"
                   f"{', inputs standardised' if report['input_norm'] else ''}"
                   f"{', trunk features normalised' if report['feature_norm'] else ''}"
                   f"{pooled}"
                   f"{weighted}), "
                   f"{report['seconds']:.0f} s\n"
                   f"world: {world_text(report['world'])}")


@app.command("dqn-probe")
def dqn_probe(
    configs: list[str] = typer.Option(["paper"], "--config", "-c", metavar="CONFIG",
                                      help="Campaign config (file or built-in name) whose learner to try; repeat "
                                           "to compare several on the same gathered steps."),
    overrides: list[str] = typer.Option([], "--set", metavar="KEY=VALUE",
                                        help="Override a config key in every config (repeatable)."),
    steps: int = typer.Option(1500, "--steps", "-n", metavar="N", help="Day-1 steps gathered on training seeds."),
    test_steps: int = typer.Option(300, "--test-steps", metavar="N", help="Test steps on held-out seeds."),
    updates: int = typer.Option(300, "--updates", metavar="N", help="DQN updates of the stream."),
    every: int = typer.Option(100, "--every", metavar="N", help="Score the held-out steps every N updates."),
    stream: str = typer.Option("depth", "--stream", metavar="NAME", help="Which modality's stream: gray or depth."),
    seed: int = typer.Option(0, "--seed", metavar="SEED", help="Which training and held-out seeds."),
    inits: int = typer.Option(1, "--inits", metavar="K",
                              help="Initialisations to train on the same steps (the campaign seed's and the next "
                                   "K-1); the figures are their mean, with the range beside."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON (a list, one report per config)."),
    quiet: bool = QuietOption,
) -> None:
    """Does a campaign's DQN learner start to tell states apart on day 1? Gathers day-1 steps (uniform actions,
    the world's real handshake outcomes), augments them as the config's campaign would (random crops, the
    mirror), trains one stream with the config's own optimiser, penalty and loss (gamma 0) and prints, every N
    updates, the held-out handshake AUC (0.5 blind, 1 separated) beside the greedy policy's accuracy, TPR and
    FPR and the best constant action. One initialisation is one draw of luck: --inits 3 says how much of a
    difference is the configs'."""
    from mdarqn_cli.config import resolve
    from mdarqn_cli.constants import MODALITIES
    from mdarqn_cli.errors import UserError
    from mdarqn_cli.evaluation.dqn_probe import day_one_data
    from mdarqn_cli.evaluation.dqn_probe import dqn_probe as run

    if stream not in MODALITIES:
        raise UserError(f"--stream: expected one of {', '.join(MODALITIES)}, got {stream!r}")
    if steps < 50 or test_steps < 1 or updates < 1 or every < 1 or inits < 1:
        raise UserError(f"need --steps >= 50, --test-steps, --updates, --every, --inits >= 1 (got {steps}, "
                        f"{test_steps}, {updates}, {every}, {inits})")
    cfgs = [(c, resolve(c, overrides=overrides)) for c in configs]
    sims = {repr(sorted(dict(cfg.env.sim).items())) for _, cfg in cfgs}
    if len(sims) > 1:
        raise UserError("--config: the configs simulate different worlds; compare learners on one world")
    progress = RichProgress(quiet or as_json)
    train, test = day_one_data(dict(cfgs[0][1].env.sim), steps, test_steps, seed=seed, stream=stream,
                               progress=progress)
    reports = []
    for name, cfg in cfgs:
        r = {"config": name, **run(cfg, updates=updates, every=every, stream=stream, seed=seed, inits=inits,
                                    data=(train, test), progress=progress)}
        reports.append(r)
        if quiet:
            emit(r, True)
    if as_json:
        typer.echo(json.dumps(reports, indent=2))
    elif not quiet:
        typer.echo(f"{stream} stream, {len(train.best)} day-1 steps ({reports[0]['train_handshake_successes']} "
                   f"successful handshakes), {len(test.best)} held-out; best constant "
                   f"{_v(reports[0]['best_constant_accuracy'])}")
        if inits > 1:
            typer.echo(f"mean over {inits} initialisations; the last column is the AUC's range (each one: --json)")
        typer.echo(f"{'config':<28}{'updates':>7}{'AUC':>6}{'acc':>6}{'TPR':>6}{'FPR':>6}  "
                   f"{'greedy W/L/V/S' if inits == 1 else 'AUC range'}")
        for r in reports:
            name = r["config"].removeprefix("ablations/")
            name = name if len(name) <= 27 else "…" + name[-26:]  # the end tells ablations apart
            for c in r["curve"]:
                tail = ("/".join(map(str, c["greedy_actions"])) if inits == 1
                        else "-".join(_v(v) for v in c["handshake_auc_range"] or [None]))
                typer.echo(f"{name:<28}{c['updates']:>7}{_v(c['handshake_auc']):>6}{_v(c['accuracy']):>6}"
                           f"{_v(c['tpr']):>6}{_v(c['fpr']):>6}  {tail}")


@app.command("reward-probe")
def reward_probe(
    config: str = typer.Option("paper-sim", "--config", "-c", metavar="CONFIG",
                               help="Campaign config (file or built-in name) whose protocol to follow: days, steps "
                                    "a day, epsilon, replay capacity, gamma, failure penalty, gesture cost, target "
                                    "copies."),
    overrides: list[str] = typer.Option([], "--set", metavar="KEY=VALUE",
                                        help="Override a config key, e.g. --set reward.failure_penalty=0.5 or a "
                                             "world variant --set env.sim.put_off_steps=8 (repeatable)."),
    runs: int = typer.Option(3, "--runs", metavar="K",
                             help="Campaigns on different training worlds; the figures are their mean, with the "
                                  "range beside."),
    detail: str = typer.Option("rule", "--detail", metavar="WHAT",
                               help="What the learner perceives: 'rule' (which of the oracle's rules decides the "
                                    "state) or 'cues' (that, with coarse cues of the person it is about)."),
    seed: int = typer.Option(0, "--seed", metavar="SEED", help="Which held-out test and live worlds."),
    test_steps: int | None = typer.Option(None, "--test-steps", metavar="N",
                                          help="Test-walk decisions (default: the config's evaluate.test_steps)."),
    workers: int = typer.Option(2, "--workers", "-w", metavar="N",
                                help="Processes for the runs (the figures do not depend on it)."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
    quiet: bool = QuietOption,
) -> None:
    """Can the world's rewards teach its labels? Runs the config's campaign protocol (collect, memory, one
    Bellman backup per target copy, evaluate) with a learner that sees exactly what the volunteers' oracle
    reads and fits its targets exactly (a table, no network), and prints each day's accuracy, TPR, FPR and
    live handshake ratio beside the best constant action, and the last day rule by rule. What it loses, it
    loses to what the rewards say: a network that sees no more than the oracle's rules would lose it too. A few
    minutes; no rendering."""
    from mdarqn_cli.errors import UserError
    from mdarqn_cli.evaluation.reward_probe import DETAILS
    from mdarqn_cli.evaluation.reward_probe import reward_probe as run

    if detail not in DETAILS:
        raise UserError(f"--detail: expected one of {', '.join(DETAILS)}, got {detail!r}")
    if runs < 1 or workers < 1 or (test_steps is not None and test_steps < 1):
        raise UserError(f"need --runs, --workers and --test-steps >= 1 (got {runs}, {workers}, {test_steps})")
    cfg = simulated_config(config, overrides)
    t0 = time.monotonic()
    report = {"config": config, **run(cfg, runs=runs, seed=seed, detail=detail, test_steps=test_steps,
                                      workers=workers, progress=RichProgress(quiet or as_json))}
    if as_json or quiet:
        emit(report, True) if quiet else typer.echo(json.dumps(report, indent=2))
        return
    c = report["constant"]
    typer.echo(f"{config}: a learner that sees what the oracle reads ({detail}), {runs} run(s), "
               f"{report['backups_per_day']} backup(s) a day, penalty {report['failure_penalty']}, gesture cost "
               f"{report['gesture_cost']:g}, memory {report['replay_capacity']:,}, {report['test_steps']} held-out "
               "test steps")
    typer.echo(f"constant actions: wait {_v(c['wait'])}, look {_v(c['look'])}, wave {_v(c['wave'])}, handshake "
               f"{_v(c['handshake'])}; ceiling {_v(report['ceiling_accuracy'])}")
    typer.echo(f"{'day':>4}{'acc':>7}{'range':>13}{'TPR':>7}{'FPR':>7}{'live':>7}   greedy W/L/H/S (run 1)")
    for d in report["days"]:
        rng = d["accuracy_range"]
        typer.echo(f"{d['day']:>4}{_v(d['accuracy']):>7}{_v(rng[0]) + '-' + _v(rng[1]):>13}{_v(d['tpr']):>7}"
                   f"{_v(d['fpr']):>7}{_v(d['live_ratio']) if d['live_ratio'] is not None else '-':>7}   "
                   + "/".join(map(str, d["per_run"][0]["greedy_actions"])))
    typer.echo(f"day {report['days'][-1]['day']} by rule (greedy summed over runs; label preference: max Q of the "
               "label minus max Q of the rest, +- its standard error from the day's targets: within about twice "
               "it, the day's sample decides)")
    typer.echo(f"{'rule':<22}{'steps':>6}{'right':>7}{'preference':>12}{'+-':>8}   greedy W/L/H/S")
    for k, r in report["last_by_rule"].items():
        if r["test_steps"]:
            se = r.get("preference_se")
            typer.echo(f"{k + ' ' + r['name']:<22}{r['test_steps']:>6}{_v(r['right']):>7}"
                       f"{_v(r['label_preference']) if r['label_preference'] is not None else '-':>12}"
                       f"{_v(se) if se is not None else '-':>8}   " + "/".join(map(str, r["greedy_actions"])))
    typer.echo(f"{time.monotonic() - t0:.0f} s")


@app.command("speed")
def speed(
    steps: int = typer.Option(200, "--steps", "-n", metavar="N", help="Decisions to time (8 rendered frames each)."),
    seed: int = typer.Option(0, "--seed", metavar="SEED", help="World seed."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """Steps per second of one process with rendering."""
    from mdarqn_cli.envs.sim.preview import speed as run_speed

    result = run_speed(steps, seed)
    if as_json:
        typer.echo(json.dumps(result))
    else:
        typer.echo(f"{result['steps_per_s']:.1f} steps/s ({result['frames_per_s']:.0f} frames/s, "
                   f"{result['steps']} steps in {result['seconds']:.1f} s; "
                   f"{result['steps_per_cpu_s']:.1f} steps per CPU second)")
