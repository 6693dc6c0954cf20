"""The learning layer's sub-command of ``assistive-marl``: ``bench --torchrl`` (entry point ``learners``
of the group ``assistive_marl.commands``). ``train`` and ``eval`` join learners with population
archives, so they live in :mod:`experiments.cli`."""

from __future__ import annotations

import argparse
import json

from tqdm import tqdm

from assistive_marl.cli import positive_int

__all__ = ["add_commands"]


def _bench_torchrl(args: argparse.Namespace) -> int:
    from assistive_marl.registration import list_envs, spec
    from learners.rl.bench import bench_collector, format_collector_table

    env_ids = args.env or list_envs()
    for env_id in env_ids:
        spec(env_id)
    results = []
    for env_id in env_ids:
        for num_envs in args.batch:
            total = 3 * max(2, args.frames // (num_envs * 50)) * num_envs * 50
            with tqdm(total=total, desc=f"collector {env_id} B={num_envs}", leave=False) as bar:
                results.append(bench_collector(env_id, num_envs, frames=args.frames, progress=bar.update))
    if args.json:
        print(json.dumps([r.as_dict() for r in results], indent=2))
    else:
        print(format_collector_table(results))
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``--torchrl`` to the env library's ``bench``."""
    bench = sub.choices["bench"]
    bench.add_argument("--torchrl", action="store_true",
                       help="raw batched steps/s against TorchRL collector frames/s (needs the train extra)")
    bench.add_argument("--batch", type=positive_int, nargs="+", default=[1, 8, 32, 64], help="with --torchrl: scene counts B")
    bench.add_argument("--frames", type=positive_int, default=20_000, help="with --torchrl: frames timed per B")
    env_bench = bench.get_default("func")
    bench.set_defaults(func=lambda args: _bench_torchrl(args) if args.torchrl else env_bench(args))
