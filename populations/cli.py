"""The population layer's sub-commands of ``assistive-marl``: ``populate`` and ``probe`` (entry point
``populations`` of the group ``assistive_marl.commands``)."""

from __future__ import annotations

import argparse
import json

from assistive_marl.cli import positive_int

__all__ = ["add_commands"]


def _cmd_populate(args: argparse.Namespace) -> int:
    from populations.build import build_population
    from populations.builtin_specs import load_spec

    spec = load_spec(args.spec)
    runs = spec.runs()
    counts = [sum(len(spec.run_condition_indices(run, split)) for run in runs) for split in ("train", "test")]
    print(f"population {spec.name!r} on {spec.env_id}: {len(runs)} co-optimization runs, {len(spec.conditions)} "
          f"conditions ({counts[0]} train / {counts[1]} test members), backend {args.backend}; the build report "
          "(how informative the humans are) is written beside the manifest")
    path = build_population(spec, args.out, backend=args.backend, workers=args.workers, address=args.address,
                            overwrite=args.overwrite)  # a bar over the runs, done / running / left and an ETA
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


def _cmd_zoo(args: argparse.Namespace) -> int:
    from populations.archive import Population
    from populations.zoo import ZOO, ZOO_DRAWS, zoo_path

    if args.rebuild:
        from populations.zoo_build import rebuild_zoo

        differing = rebuild_zoo(args.rebuild, args.name or ZOO, workers=args.workers)
        for name, files in differing.items():
            print(f"{name}: " + ("every weight hash equals the shipped archive's" if not files else f"{len(files)} files differ: {files}"))
        return 1 if any(differing.values()) else 0
    print("| name | env | runs | train / test members | loads as |")
    print("|---|---|---|---|---|")
    for name in args.name or (*ZOO, *ZOO_DRAWS):
        population = Population.load(zoo_path(name))
        counts = [len(population.members(split)) for split in ("train", "test")]
        print(f"| {name} | {population.env_id} | {len(population.manifest['runs'])} | {counts[0]} / {counts[1]} | zoo:{name} |")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``populate``, ``probe`` and ``zoo``."""
    populate = sub.add_parser("populate", help="build a human population archive by co-optimization")
    populate.add_argument("spec", help="built-in spec (reacher, reacher-v0, itch-d1, itch-d2, itch-d3, bathing, itch-mini) or a .json spec file")
    populate.add_argument("--out", required=True, help="archive directory to create")
    populate.add_argument("--backend", choices=("local", "ray"), default="local",
                          help="run jobs as local processes, or as Ray tasks (needs the distributed extra)")
    populate.add_argument("--workers", type=positive_int, default=None, help="parallel jobs (default: one per core, at most one per run)")
    populate.add_argument("--address", default=None, help="with --backend ray: address of a running Ray cluster")
    populate.add_argument("--overwrite", action="store_true", help="replace an existing archive at --out")
    populate.set_defaults(func=_cmd_populate)

    probe = sub.add_parser("probe", help="how informative a population's humans are, and how good its experts")
    probe.add_argument("population", help="population archive directory, or zoo:NAME")
    probe.add_argument("--episodes", type=positive_int, default=2, help="episodes per member")
    probe.add_argument("--window", type=positive_int, default=20, help="human actions the task is decoded from")
    probe.add_argument("--json", action="store_true", help="print JSON instead of a Markdown table")
    probe.set_defaults(func=_cmd_probe)

    zoo = sub.add_parser("zoo", help="the populations shipped in the package (load them as zoo:NAME), or rebuild and compare them")
    zoo.add_argument("name", nargs="*", help="zoo archives (default: all; --rebuild: the six, not the draws)")
    zoo.add_argument("--rebuild", metavar="DIR", default=None,
                     help="build them again from their specs into DIR and compare every weight hash with the shipped one")
    zoo.add_argument("--workers", type=positive_int, default=None, help="with --rebuild: parallel co-optimization runs")
    zoo.set_defaults(func=_cmd_zoo)
