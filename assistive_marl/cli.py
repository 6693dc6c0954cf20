"""The ``assistive-marl`` command: list envs, render an episode to GIF, benchmark the envs, write docs."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from typing import Sequence

from tqdm import tqdm

from assistive_marl.core import AGENTS
from assistive_marl.registration import list_envs, make, spec

__all__ = ["main", "build_parser"]


def _cmd_envs(args: argparse.Namespace) -> int:
    rows = []
    for env_id in list_envs():
        env = make(env_id)
        row = {
            "id": env_id,
            "summary": spec(env_id).summary,
            "agents": {
                a: {
                    "observation": list(env.observation_space(a).shape),
                    "action": list(env.action_space(a).shape),
                }
                for a in AGENTS
            },
            "max_steps": env.max_steps,
        }
        env.close()
        rows.append(row)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for row in rows:
        print(f"{row['id']}: {row['summary']} (horizon {row['max_steps']})")
        for agent, sp in row["agents"].items():
            print(f"  {agent}: observation Box{tuple(sp['observation'])}, action Box{tuple(sp['action'])} in [-1, 1]")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    from assistive_marl.rendering import render_episode, save_gif

    spec(args.env)  # a clear error for an unknown id before any work
    with tqdm(total=args.steps, desc=f"render {args.env}", unit="step") as bar:
        frames = render_episode(
            args.env, steps=args.steps, seed=args.seed, policy=args.policy, width=args.width,
            height=args.height, every=args.every, progress=bar.update,
        )
    save_gif(frames, args.out, fps=max(1, 10 // args.every))
    print(f"wrote {len(frames)} frames to {args.out}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from assistive_marl.bench import bench_env, format_table

    env_ids = args.env or list_envs()
    for env_id in env_ids:
        spec(env_id)
    if args.torchrl:
        return _bench_torchrl(args, env_ids)
    results = []
    for env_id in env_ids:
        with tqdm(total=args.steps // 1000 * 1000 + args.resets // 100 * 100, desc=f"bench {env_id}", leave=False) as bar:
            results.append(bench_env(env_id, steps=args.steps, resets=args.resets, progress=bar.update))
    if args.json:
        print(json.dumps([r.as_dict() for r in results], indent=2))
    else:
        print(format_table(results))
    return 0


def _cmd_docs(args: argparse.Namespace) -> int:
    from assistive_marl.docpages import write_env_pages

    for path in write_env_pages(args.out):
        print(f"wrote {path}")
    return 0


def _bench_torchrl(args: argparse.Namespace, env_ids: list[str]) -> int:
    try:
        from learners.bench_torchrl import bench_collector, format_collector_table
    except ImportError as err:
        raise ValueError(f"--torchrl needs the train extra (pip install 'assistive-marl[train]'): {err}") from err
    results = []
    for env_id in env_ids:
        for num_envs in args.batch:
            with tqdm(total=3 * max(2, args.frames // (num_envs * 50)) * num_envs * 50, desc=f"collector {env_id} B={num_envs}", leave=False) as bar:
                results.append(bench_collector(env_id, num_envs, frames=args.frames, progress=bar.update))
    if args.json:
        print(json.dumps([r.as_dict() for r in results], indent=2))
    else:
        print(format_collector_table(results))
    return 0


def _cmd_populate(args: argparse.Namespace) -> int:
    try:
        from populations.build import build_population
        from populations.specs import load_spec
    except ImportError as err:
        raise ValueError(f"populate needs the train extra (pip install 'assistive-marl[train]'): {err}") from err
    spec = load_spec(args.spec)
    runs = spec.runs()
    counts = [sum(len(spec.run_condition_indices(run, split)) for run in runs) for split in ("train", "test")]
    print(f"population {spec.name!r} on {spec.env_id}: {len(runs)} co-optimization runs, {len(spec.conditions)} "
          f"conditions ({counts[0]} train / {counts[1]} test members), backend {args.backend}; the build report "
          "(how informative the humans are) is written beside the manifest")
    with tqdm(total=len(runs), desc="runs", unit="run", disable=len(runs) == 1) as bar:
        path = build_population(spec, args.out, backend=args.backend, workers=args.workers, address=args.address,
                                overwrite=args.overwrite, on_run_done=lambda r: bar.update(1))
    print(f"wrote {path}")
    return 0


def _cmd_probe(args: argparse.Namespace) -> int:
    from populations.archive import Population
    from populations.probe import probe_population, probe_table

    population = Population.load(args.population)
    report = probe_population(population, episodes=args.episodes, window=args.window)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"population {report['population']!r} on {report['env_id']}: humans rolled with their experts, "
              f"{args.episodes} episodes per member; decoding from the first {args.window} human actions")
        print(probe_table(report))
    return 0


def _parse_overrides(pairs: list[str]) -> dict:
    overrides = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep:
            raise ValueError(f"--set {pair!r}: expected KEY=VALUE")
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError:
            overrides[key] = value
    return overrides


def _cmd_train(args: argparse.Namespace) -> int:
    from learners.base import get_learner, make_config
    from populations.archive import Population

    population = Population.load(args.population)
    config = make_config(args.learner, {**_parse_overrides(args.set), "seed": args.seed})
    out = args.out or f"runs/{population.spec.name}/{args.learner}-s{args.seed}"
    get_learner(args.learner)(config).train(population, out)
    print(f"trained {args.learner} in {out}")
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    import numpy as np

    from learners.base import get_learner, make_config
    from learners.builtin import load_trained
    from learners.evaluation import EXPERT, ZERO, member_returns, normalized_rewards
    from populations.archive import Population

    population = Population.load(args.population)
    with open(f"{args.run}/learner.json", encoding="utf-8") as handle:
        info = json.load(handle)
    policy = load_trained(args.run)
    learner = get_learner(info["learner"])(make_config(info["learner"], info["config"]))
    for split, label in (("train", "IND"), ("test", "OOD")):
        members = population.members(split)
        zero = member_returns(population, members, ZERO, args.episodes)
        expert = member_returns(population, members, EXPERT, args.episodes)
        learned = member_returns(population, members, policy, args.episodes)
        score, skipped = normalized_rewards(learned, zero, expert)
        print(f"{label}: normalized reward {score:.3f} over {len(members) - skipped} members")
        if args.adapt and split == "test":
            adapted = np.array([member_returns(population, [m], learner.adapt(policy, population, m), args.episodes)[0] for m in members])
            print(f"{label} with test-time adaptation: {normalized_rewards(adapted, zero, expert)[0]:.3f}")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from populations.reproduce import run_preset

    learners = tuple(args.learners.split(",")) if args.learners else None
    report = run_preset(args.preset, args.out, backend=args.backend, workers=args.workers, learners=learners)
    with open(f"{args.out}/results.md", encoding="utf-8") as handle:
        print(handle.read())
    return 0 if report["rows"] else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="assistive-marl", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", required=True)

    envs = sub.add_parser("envs", help="list env ids, agents and spaces")
    envs.add_argument("--json", action="store_true", help="print JSON instead of text")
    envs.set_defaults(func=_cmd_envs)

    render = sub.add_parser("render", help="render one episode to a GIF, headless")
    render.add_argument("env", help="env id, e.g. ItchScratching-v0")
    render.add_argument("--out", required=True, help="output .gif path")
    render.add_argument("--policy", choices=("demo", "random", "zero"), default="demo",
                        help="who acts: a scripted privileged demo, random actions, or nobody")
    render.add_argument("--steps", type=int, default=100, help="env steps to render (at most the horizon)")
    render.add_argument("--seed", type=int, default=0, help="reset seed")
    render.add_argument("--width", type=int, default=320, help="frame width, px")
    render.add_argument("--height", type=int, default=240, help="frame height, px")
    render.add_argument("--every", type=int, default=1, help="keep every N-th frame")
    render.set_defaults(func=_cmd_render)

    bench = sub.add_parser("bench", help="steps/s, reset times, physics share and memory per env")
    bench.add_argument("--env", action="append", help="env id (repeatable); default: all")
    bench.add_argument("--steps", type=int, default=20_000, help="random-action steps per pass")
    bench.add_argument("--resets", type=int, default=2_000, help="resets timed (and memory growth over them)")
    bench.add_argument("--json", action="store_true", help="print JSON instead of a Markdown table")
    bench.add_argument("--torchrl", action="store_true",
                       help="raw batched steps/s against TorchRL collector frames/s (needs the train extra)")
    bench.add_argument("--batch", type=int, nargs="+", default=[1, 8, 32, 64], help="with --torchrl: scene counts B")
    bench.add_argument("--frames", type=int, default=20_000, help="with --torchrl: frames timed per B")
    bench.set_defaults(func=_cmd_bench)

    populate = sub.add_parser("populate", help="build a human population archive by co-optimization")
    populate.add_argument("spec", help="built-in spec (reacher, reacher-v0, itch-d1, itch-d2, itch-d3, bathing, itch-mini) or a .json spec file")
    populate.add_argument("--out", required=True, help="archive directory to create")
    populate.add_argument("--backend", choices=("local", "ray"), default="local",
                          help="run jobs as local processes, or as Ray tasks (needs the distributed extra)")
    populate.add_argument("--workers", type=int, default=None, help="parallel jobs (default: one per core, at most one per run)")
    populate.add_argument("--address", default=None, help="with --backend ray: address of a running Ray cluster")
    populate.add_argument("--overwrite", action="store_true", help="replace an existing archive at --out")
    populate.set_defaults(func=_cmd_populate)

    probe = sub.add_parser("probe", help="how informative a population's humans are, and how good its experts")
    probe.add_argument("population", help="population archive directory")
    probe.add_argument("--episodes", type=int, default=2, help="episodes per member")
    probe.add_argument("--window", type=int, default=20, help="human actions the task is decoded from")
    probe.add_argument("--json", action="store_true", help="print JSON instead of a Markdown table")
    probe.set_defaults(func=_cmd_probe)

    train = sub.add_parser("train", help="train a robot learner against a population's train humans")
    train.add_argument("learner", help="learner name (palm, rnn, mlp, oracle, or a plug-in's)")
    train.add_argument("--population", required=True, help="population archive directory")
    train.add_argument("--out", default=None, help="run directory (default runs/<spec>/<learner>-s<seed>)")
    train.add_argument("--seed", type=int, default=0, help="training seed")
    train.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config field")
    train.set_defaults(func=_cmd_train)

    evaluate = sub.add_parser("eval", help="normalized reward of a trained run, IND and OOD")
    evaluate.add_argument("run", help="run directory written by train")
    evaluate.add_argument("--population", required=True, help="population archive directory")
    evaluate.add_argument("--adapt", action="store_true", help="also adapt to each OOD human first (PALM)")
    evaluate.add_argument("--episodes", type=int, default=2, help="evaluation episodes per member")
    evaluate.set_defaults(func=_cmd_eval)

    reproduce = sub.add_parser("reproduce", help="the whole pipeline: populations, learners over seeds, table and chart")
    reproduce.add_argument("--preset", choices=("quick", "smoke", "paper"), default="quick",
                           help="scale: quick (README default: reacher v1 and itch D1, 3 seeds), smoke (seconds, for tests), paper (the seed's)")
    reproduce.add_argument("--learners", default=None, help="comma-separated learners to train (default: the preset's)")
    reproduce.add_argument("--out", default="results/quick", help="results directory")
    reproduce.add_argument("--backend", choices=("local", "ray"), default="local",
                           help="where co-optimization runs go (training jobs use local processes)")
    reproduce.add_argument("--workers", type=int, default=None,
                           help="parallel jobs, co-optimization and training alike (default: one per core)")
    reproduce.set_defaults(func=_cmd_reproduce)

    docs = sub.add_parser("docs", help="write the env doc pages from the env docstrings")
    docs.add_argument("--out", default="docs/envs", help="output directory")
    docs.set_defaults(func=_cmd_docs)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.func(args) or 0)
    except ValueError as err:
        print(f"assistive-marl: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
