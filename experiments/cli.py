"""The experiment layer's sub-commands of ``assistive-marl``: ``train`` and ``eval`` (a learner with a
population archive) and ``reproduce`` (the pipeline); entry point ``experiments`` of the group
``assistive_marl.commands``."""

from __future__ import annotations

import argparse
import json

from assistive_marl.cli import nonnegative_int, positive_float, positive_int

__all__ = ["add_commands", "parse_overrides"]


def parse_overrides(pairs: list[str], owned: dict[str, str] | None = None) -> dict:
    """``KEY=VALUE`` pairs as a dict, values parsed as JSON where they are JSON (else kept as strings).
    ``owned``: keys the command sets itself, with the option that sets them: a ``--set`` of one is
    refused (it would be overridden without a word)."""
    overrides = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep:
            raise ValueError(f"--set {pair!r}: expected KEY=VALUE")
        if owned and key in owned:
            raise ValueError(f"--set {key}: this command sets {key} from {owned[key]}; expected {owned[key]}, not --set {key}")
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError:
            overrides[key] = value
    return overrides


def adapter_plan(names: list[str], pairs: list[str], learner, policy, run: str) -> list:
    """The adapters ``names`` (``--adapter``) with their settings from ``pairs`` (``--set
    ADAPTER.KEY=VALUE``, or ``KEY=VALUE`` when one adapter owns the key), each checked against the frozen
    run ``run`` (``learner`` and its ``policy``): a training setting, a setting of an adapter not named,
    or an adapter that does not apply to the run is refused with what is accepted."""
    import dataclasses

    from learners.adapters import get_adapter, make_adapter

    def field_of(name: str, key: str) -> bool:
        return key in {f.name for f in dataclasses.fields(get_adapter(name).config_class)}

    names = list(dict.fromkeys(names))
    settings: dict[str, dict] = {name: {} for name in names}
    training = {f.name for f in dataclasses.fields(learner.config)}
    for key, value in parse_overrides(pairs).items():
        adapter, dot, field = key.partition(".")
        if not dot:
            owners = [name for name in names if field_of(name, key)]
            if len(owners) > 1:
                raise ValueError(f"--set {key}: a setting of several adapters run ({owners}); expected ADAPTER.{key}=VALUE")
            if not owners and key in training:
                raise ValueError(f"--set {key}: a training setting of learner {learner.name!r}, frozen in {run}; "
                                 "expected an adapter's setting, --set ADAPTER.KEY=VALUE")
            if not owners:
                raise ValueError(f"--set {key}: no adapter run here has it (adapters run: {names or 'none'}; --adapter NAME "
                                 "runs one); expected ADAPTER.KEY=VALUE")
            adapter, field = owners[0], key
        get_adapter(adapter)  # an unknown adapter: refused with the known ones
        if adapter not in settings:
            raise ValueError(f"--set {key}: adapter {adapter!r} is not run by this command; add --adapter {adapter}")
        settings[adapter][field] = value
    plan = [make_adapter(name, values) for name, values in settings.items()]
    for adapter in plan:
        if not adapter.applies_to(policy):
            raise ValueError(f"--adapter {adapter.name}: does not apply to {run} (learner {learner.name!r}'s robot); "
                             "expected a run whose robot it adapts (docs/learners.md, Adapters)")
    return plan


def _cmd_train(args: argparse.Namespace) -> int:
    from learners.api import get_learner, make_config
    from populations.archive import Population

    population = Population.load(args.population)
    config = make_config(args.learner, {**parse_overrides(args.set, owned={"seed": "--seed"}), "seed": args.seed})
    out = args.out or f"runs/{population.spec.name}/{args.learner}-s{args.seed}"
    get_learner(args.learner)(config).train(population, out)
    print(f"trained {args.learner} in {out}")
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    import dataclasses

    import numpy as np

    from experiments.tables import write_json
    from learners.api import read_run_info
    from learners.evaluation import evaluate_learner, evaluate_reference, normalized_mean_return, normalized_rewards
    from populations.archive import Population

    learner, _ = read_run_info(args.run)  # a clear error for a directory that is not a training run
    policy = type(learner).load(args.run)
    plan = adapter_plan(args.adapter + (["algorithm2"] if args.adapt else []), args.set, learner, policy, args.run)
    population = Population.load(args.population)
    if args.adapt_only and not any(adapter.kind == "between" for adapter in plan):
        raise ValueError("--adapt-only: needs an adapter that adapts between episodes (--adapt, or --adapter algorithm2)")
    result = evaluate_learner(learner, policy, population, args.episodes, adapters=plan, adapt_members=args.adapt_members,
                              splits=() if args.adapt_only else ("train", "test"), adapt_split=args.adapt_split)
    needed = (args.adapt_split,) if args.adapt_only else ("train", "test")  # references on the splits the rows read
    zero, expert = (evaluate_reference(population, name, args.episodes, splits=needed) for name in ("zero", "expert"))
    rows = [] if args.adapt_only else [("IND", "train", "train"), ("OOD", "test", "test")]
    where = "OOD" if args.adapt_split == "test" else "IND"
    rows += [(f"{where} before adaptation (same members)", args.adapt_split, "adapted_before"),
             (f"{where} adapted", args.adapt_split, "adapted")] if "adapted" in result else []
    for split, name in (("train", "IND"), ("test", "OOD")):  # within-episode adaptation (e.g. --adapter online-offset)
        rows += [(f"{name} without adapting, episodes 2+ with each person", split, f"online_{split}_before"),
                 (f"{name} adapting online, episodes 2+ with each person", split, f"online_{split}")] if f"online_{split}" in result else []
    for label, split, key in rows:
        learned = np.array(result[key]["returns"])
        n = len(learned)
        floor, top = np.array(zero[split]["returns"][:n]), np.array(expert[split]["returns"][:n])
        score, skipped = normalized_rewards(learned, floor, top)
        pooled = normalized_mean_return(learned, floor, top)
        result[key]["normalized_reward"], result[key]["normalized_mean_return"] = score, pooled
        metric = float(np.mean(result[key]["metric"]))
        print(f"{label}: normalized reward {score:.3f} over {n - skipped} members, normalized mean return {pooled:.3f}; "
              f"{result[key]['metric_name']} {metric:.3f}")
    if "adaptation" in result:
        print(f"adaptation settings chosen on train humans: {json.dumps(result['adaptation'])}")
    if "online" in result:
        print(f"within-episode adaptation: {json.dumps(result['online'])}")
    if args.json:
        write_json(args.json, {"run": args.run, "config": dataclasses.asdict(learner.config), "adapt_split": args.adapt_split,
                               "adapter_configs": {a.name: dataclasses.asdict(a.config) for a in plan}, **result})
    return 0


def _cmd_latents(args: argparse.Namespace) -> int:
    from experiments.latents import has_latent, latent_points, latent_report, plot_latents
    from learners.api import read_run_info
    from populations.archive import Population

    learner, _ = read_run_info(args.run)
    policy = type(learner).load(args.run)
    population = Population.load(args.population)
    if not has_latent(policy, population):
        raise ValueError(f"{args.run}: learner {learner.name!r} shows no latent (its policy's latent() is None)")
    points = latent_points(population, policy, episodes=args.episodes)
    report = latent_report(points)
    title = f"{learner.name} on {population.spec.name}: test decoding R^2 {report['decoding_r2_test']:.2f}"
    plot_latents(points, population.env_id, args.out, title)
    print(json.dumps(report, indent=2))
    print(f"wrote {args.out}")
    return 0


def draw_list(text: str) -> tuple[int, ...]:
    """``--draws``: comma-separated replicate numbers (0, 1, ...)."""
    try:
        draws = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated draw numbers such as 0,1,2, got {text!r}") from None
    if not draws:
        raise argparse.ArgumentTypeError(f"expected at least one draw number, got {text!r}")
    return draws


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from experiments.pipeline import run_preset

    learners = tuple(args.learners.split(",")) if args.learners else None
    specs = tuple(s.strip() for s in args.specs.split(",") if s.strip()) if args.specs is not None else None
    report = run_preset(args.preset, args.out, backend=args.backend, workers=args.workers, learners=learners,
                        address=args.address, tables_only=args.tables_only, specs=specs,
                        build_populations=args.build_populations, draws=args.draws)
    with open(f"{args.out}/results.md", encoding="utf-8") as handle:
        print(handle.read())
    return 0 if report["rows"] else 1


def _cmd_export(args: argparse.Namespace) -> int:
    from experiments.records import export_results

    counts = export_results(args.out, args.dest, unfinished=args.unfinished, weights=not args.no_weights)
    print(f"{args.dest}: {counts['finished jobs']} finished jobs exported, {counts['unfinished jobs copied']} unfinished "
          f"copied to resume from their checkpoints, {counts['unfinished jobs left behind']} unfinished left behind "
          f"(run reproduce with the same preset and --out {args.dest} to read them and run the rest)")
    return 0


def _replay(args: argparse.Namespace) -> int:
    import pybullet as p

    from experiments.sessions import load_session, replay

    if args.env or args.robot or args.record:
        raise ValueError("play --replay FILE: takes no ENV, --robot or --record (the file names its env and robot)")
    session = load_session(args.replay)
    print(f"replaying {args.replay}: {session.meta['env_id']}, {session.episodes} episodes, robot {session.meta['robot']}")
    try:
        rewards = replay(session, render_mode="human", fps=args.fps)
    except p.error as err:
        raise ValueError(f"play: could not open the PyBullet GUI ({err}); it needs a display (e.g. Xvfb)") from None
    print(f"replayed {len(rewards)} steps; return {sum(rewards):.1f} (recorded {float(session.reward.sum()):.1f})")
    return 0


def _cmd_play(args: argparse.Namespace) -> int:
    import pybullet as p

    from experiments.play import find_member, play, with_adapters
    from learners.api import read_run_info

    if args.replay:
        return _replay(args)
    if not (args.env and args.robot):
        raise ValueError("play: expected ENV and --robot RUN (or --replay FILE)")
    learner, _ = read_run_info(args.robot)  # a clear error for a directory that is not a training run
    policy = type(learner).load(args.robot)
    plan = adapter_plan(args.adapter, args.set, learner, policy, args.robot)
    condition, population, member = None, None, None
    if args.population:
        from populations.archive import Population

        population = Population.load(args.population)
        member = find_member(population, args.member)
        condition = member.condition
        print(f"you play member {member.id} ({member.split} split): condition {condition}")
    policy, adapt = with_adapters(policy, learner, plan, population)  # one that adapts to you within the episode, if asked
    try:
        steps = play(args.env, policy, None, episodes=args.episodes, adapt=adapt, condition=condition, render_mode="human",
                     fps=args.fps)
    except p.error as err:
        raise ValueError(f"play: could not open the PyBullet GUI ({err}); it needs a display (e.g. Xvfb)") from None
    returns: dict[int, float] = {}
    for step in steps:
        returns[step.episode] = returns.get(step.episode, 0.0) + step.reward
    print("episode returns: " + ", ".join(f"{k}: {v:.1f}" for k, v in returns.items()))
    if args.record:
        from experiments.sessions import save_session

        save_session(args.record, steps, env_id=args.env, condition=condition, seed=0, robot=args.robot,
                     adapters=[a.name for a in plan], member=None if member is None else member.id)
        print(f"session saved to {args.record} ({len(steps)} steps; experiments.sessions.load_session reads it)")
    return 0


def _cmd_bench_learner(args: argparse.Namespace) -> int:
    from learners.learner_bench import bench_learner, format_learner_table
    from populations.archive import Population

    if not args.population:
        raise ValueError("bench --learner: expected --population DIR (a population archive whose train humans it steps)")
    population = Population.load(args.population)
    overrides = parse_overrides(args.set, owned={"iterations": "--iterations", "seed": "its fixed seed 0"})
    results = [bench_learner(name, population, overrides, iterations=args.iterations)
               for name in args.learner]
    print(json.dumps([r.as_dict() for r in results], indent=2) if args.json else format_learner_table(results))
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``train``, ``eval``, ``latents``, ``reproduce`` and ``bench --learner``."""
    from experiments.presets import PRESETS

    play = sub.add_parser("play", help="drive the human with the keyboard in the PyBullet GUI while a trained robot assists")
    play.add_argument("env", nargs="?", default=None, help="env id, e.g. AssistiveReacher-v1")
    play.add_argument("--robot", default=None, help="run directory written by train (its robot assists you)")
    play.add_argument("--record", default=None, metavar="FILE",
                      help="save the session (both agents' observations and actions, rewards, the robot's latent; .npz)")
    play.add_argument("--replay", default=None, metavar="FILE", help="show a recorded session again in the GUI")
    play.add_argument("--population", default=None, help="population archive or zoo:NAME: play one of its members' conditions")
    play.add_argument("--member", default=None, help="with --population: the member id (default: the first test member)")
    play.add_argument("--episodes", type=positive_int, default=5, help="episodes to play (q quits early)")
    play.add_argument("--fps", type=positive_float, default=10.0, help="steps per second (a 100-step episode lasts 10 s at 10)")
    play.add_argument("--adapter", action="append", default=[],
                      help="online-offset: the robot adapts to you at every step (PALM); algorithm2: the t key's settings")
    play.add_argument("--set", action="append", default=[], metavar="ADAPTER.KEY=VALUE",
                      help="an adapter's setting, e.g. online-offset.lr=0.2 (the run's training settings are frozen)")
    play.set_defaults(func=_cmd_play)

    bench = sub.choices["bench"]
    bench.add_argument("--learner", action="append", default=[],
                       help="time one training iteration of this learner (repeatable), at the paper's budget: rollout "
                            "(physics, frozen humans, experts, the learner's forward passes) and updates; needs --population")
    bench.add_argument("--population", default=None, help="with --learner: population archive directory, or zoo:NAME")
    bench.add_argument("--iterations", type=positive_int, default=1, help="with --learner: iterations timed (their mean is printed)")
    bench.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="with --learner: override a config field (e.g. num_envs=32)")
    below = bench.get_default("func")
    bench.set_defaults(func=lambda args: _cmd_bench_learner(args) if args.learner else below(args))

    train = sub.add_parser("train", help="train a robot learner against a population's train humans")
    train.add_argument("learner", help="learner name (palm, rnn, mlp, oracle, or a plug-in's)")
    train.add_argument("--population", required=True, help="population archive directory, or zoo:NAME (a shipped one)")
    train.add_argument("--out", default=None, help="run directory (default runs/<spec>/<learner>-s<seed>)")
    train.add_argument("--seed", type=nonnegative_int, default=0, help="training seed")
    train.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config field")
    train.set_defaults(func=_cmd_train)

    evaluate = sub.add_parser("eval", help="normalized reward and task metric of a trained run, IND and OOD")
    evaluate.add_argument("run", help="run directory written by train")
    evaluate.add_argument("--population", required=True, help="population archive directory, or zoo:NAME (a shipped one)")
    evaluate.add_argument("--adapter", action="append", default=[],
                          help="also run this adapter (repeatable): algorithm2 (adapts to each OOD human before scoring), "
                               "online-offset (adapts within the episode, on both splits)")
    evaluate.add_argument("--adapt", action="store_true", help="--adapter algorithm2, as reproduce does for PALM")
    evaluate.add_argument("--adapt-members", type=positive_int, default=None, help="with --adapt: the first N OOD humans (default all)")
    evaluate.add_argument("--adapt-only", action="store_true",
                          help="with --adapt: only the adapted OOD humans, before and after (skip the whole splits)")
    evaluate.add_argument("--adapt-split", choices=("test", "train"), default="test",
                          help="with --adapt: the humans adapted to (train: a diagnostic of the adaptation in distribution)")
    evaluate.add_argument("--episodes", type=positive_int, default=2, help="evaluation episodes per member")
    evaluate.add_argument("--set", action="append", default=[], metavar="ADAPTER.KEY=VALUE",
                          help="an adapter's setting, e.g. algorithm2.episodes=5 (KEY=VALUE when one adapter runs); "
                               "training settings are frozen in the run and refused")
    evaluate.add_argument("--json", default=None, metavar="PATH", help="also write the evaluation (per-member returns, scores) here")
    evaluate.set_defaults(func=_cmd_eval)

    latents = sub.add_parser("latents", help="a trained run's latents with train and test humans, coloured by their task")
    latents.add_argument("run", help="run directory written by train (a learner with a latent: palm, rma-*, vrnn, ...)")
    latents.add_argument("--population", required=True, help="population archive directory, or zoo:NAME (a shipped one)")
    latents.add_argument("--out", required=True, help="output .png path")
    latents.add_argument("--episodes", type=positive_int, default=2, help="episodes per member")
    latents.set_defaults(func=_cmd_latents)

    reproduce = sub.add_parser("reproduce", help="the whole pipeline: populations, learners over seeds, table and chart")
    reproduce.add_argument("--preset", choices=sorted(PRESETS), default="quick",
                           help="scale: quick (README default: reacher v1 and itch D1, 3 seeds), smoke (seconds, for tests), "
                                "standard (the five settings, every learner, 3 seeds), paper (the paper's), paper-core (the paper's budget on the zoo reacher and itch D1), paper-reacher (its reacher PALM and RNN over 10 seeds), protocol (10 replicates on population draws, docs/protocol.md), new-people-screen (the new-people candidates on itch D2's draws 0-2, docs/new-people.md)")
    reproduce.add_argument("--learners", default=None, help="comma-separated learners to train (default: the preset's)")
    reproduce.add_argument("--specs", default=None,
                           help="comma-separated populations of the preset to run (default all), e.g. reacher-far")
    reproduce.add_argument("--draws", type=draw_list, default=None,
                           help="with a preset of population draws (protocol): only these replicates, e.g. 0,1,2 for a "
                                "screen (each still meets the next draw's people, and trains with the others' where its row does)")
    reproduce.add_argument("--out", default="results/quick", help="results directory")
    reproduce.add_argument("--backend", choices=("local", "ray"), default="local",
                           help="where co-optimization runs and training jobs go: local processes, or Ray tasks "
                                "(needs the distributed extra; no shared disk: files travel with the tasks)")
    reproduce.add_argument("--tables-only", action="store_true",
                           help="run nothing: write the tables of the jobs finished so far (a running or interrupted directory)")
    reproduce.add_argument("--build-populations", action="store_true",
                           help="co-optimize the populations the preset takes from the zoo (the same specs; quick: "
                                "byte-identical weights, about 15 min more on 2 cores) instead of reading them")
    reproduce.add_argument("--address", default=None, help="with --backend ray: address of a running Ray cluster (HEAD:PORT)")
    reproduce.add_argument("--workers", type=positive_int, default=None,
                           help="parallel jobs, co-optimization and training alike (default: one per core)")
    reproduce.set_defaults(func=_cmd_reproduce)

    export = sub.add_parser("export", help="copy a results directory's finished jobs (latest checkpoints only) to read or "
                                           "resume it on another machine")
    export.add_argument("out", help="results directory (the --out of reproduce)")
    export.add_argument("dest", help="directory to copy them into (created; exporting again updates it)")
    export.add_argument("--unfinished", action="store_true",
                        help="copy the started but unfinished jobs too (latest checkpoint), so reproduce on DEST resumes "
                             "them instead of starting them again")
    export.add_argument("--no-weights", action="store_true",
                        help="finished jobs without their checkpoints: the tables' files only, 7-13 %% of the space "
                             "(their policies cannot be loaded from DEST)")
    export.set_defaults(func=_cmd_export)
