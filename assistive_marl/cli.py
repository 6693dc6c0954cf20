"""The ``assistive-marl`` command: envs, render, bench and docs here; the layers above add theirs.

The env library's own sub-commands list the envs, render an episode to a GIF, benchmark the envs
and write the env doc pages. Learning (``train``, ``eval``, ``bench --torchrl``), populations
(``populate``, ``probe``) and the pipeline (``reproduce``) come from the packages above through the
entry-point group ``assistive_marl.commands``, so this module never imports them.
"""

from __future__ import annotations

import argparse
import faulthandler
import json
import logging
import math
import os
import signal
import sys
from importlib.metadata import entry_points
from typing import Callable, Sequence

from tqdm import tqdm

from assistive_marl.core import AGENTS
from assistive_marl.determinism import pin_cpu_paths
from assistive_marl.registration import list_envs, make, spec
from assistive_marl.vector import DEFAULT_SCENE_BUDGET, SCENE_BUDGET_VARIABLE

__all__ = ["COMMANDS_GROUP", "main", "build_parser"]

COMMANDS_GROUP = "assistive_marl.commands"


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
    from assistive_marl.bench import bench_env, format_packing_table, format_table, packing_figures

    env_ids = args.env or list_envs()
    for env_id in env_ids:
        spec(env_id)
    if args.packing:
        rows = [packing_figures(env_id, steps=args.steps) for env_id in tqdm(env_ids, desc="bench --packing", leave=False)]
        print(json.dumps(rows, indent=2) if args.json else format_packing_table(rows))
        return 0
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

    for path in write_env_pages(args.out, args.images):
        print(f"wrote {path}")
    return 0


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
    render.add_argument("--steps", type=positive_int, default=100, help="env steps to render (at most the horizon)")
    render.add_argument("--seed", type=nonnegative_int, default=0, help="reset seed")
    render.add_argument("--width", type=positive_int, default=320, help="frame width, px")
    render.add_argument("--height", type=positive_int, default=240, help="frame height, px")
    render.add_argument("--every", type=positive_int, default=1, help="keep every N-th frame")
    render.set_defaults(func=_cmd_render)

    bench = sub.add_parser("bench", help="steps/s, reset times, physics share and memory per env")
    bench.add_argument("--env", action="append", help="env id (repeatable); default: all")
    bench.add_argument("--steps", type=positive_int, default=20_000, help="random-action steps per pass")
    bench.add_argument("--resets", type=positive_int, default=2_000, help="resets timed (and memory growth over them)")
    bench.add_argument("--json", action="store_true", help="print JSON instead of a Markdown table")
    bench.add_argument("--packing", action="store_true",
                       help="memory a scene and vector steps/s, a PyBullet client per scene against 16 scenes in one")
    bench.set_defaults(func=_cmd_bench)

    docs = sub.add_parser("docs", help="write the env doc pages from the env docstrings")
    docs.add_argument("--out", default="docs/envs", help="output directory")
    docs.add_argument("--images", default="docs/img", help="directory of the envs' GIFs (<id>.gif; `render` makes them), shown on their pages")
    docs.set_defaults(func=_cmd_docs)
    for add_commands in _command_plugins():
        add_commands(sub)
    for name in SCENE_COMMANDS:
        if name in sub.choices:
            sub.choices[name].add_argument(
                "--max-scenes", type=positive_int, default=None, metavar="N",
                help=f"scenes alive at once per job (about 35 MB each; default {DEFAULT_SCENE_BUDGET}; sets ${SCENE_BUDGET_VARIABLE} "
                     "for the workers too); changes no number, only memory")
    return parser


#: the commands that play many scenes: they take ``--max-scenes``
SCENE_COMMANDS = ("bench", "train", "eval", "latents", "reproduce", "populate", "probe", "zoo")


def positive_int(text: str) -> int:
    """An argparse type: an int >= 1, else the option's error names what was expected and what came."""
    return _int_at_least(text, 1, "a positive int")


def nonnegative_int(text: str) -> int:
    """An argparse type: an int >= 0 (a seed)."""
    return _int_at_least(text, 0, "an int >= 0")


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0 (a rate, e.g. frames per second)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def _int_at_least(text: str, low: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return value


def _command_plugins() -> list[Callable[[argparse._SubParsersAction], None]]:
    """The sub-commands of the layers above the env library (learners, populations, experiments) and of
    other packages: functions ``add_commands(subparsers)`` declared in the entry-point group
    ``assistive_marl.commands``, in the order of their names. The env library imports none of them."""
    return [ep.load() for ep in sorted(entry_points(group=COMMANDS_GROUP), key=lambda ep: ep.name)]


class StopRequested(KeyboardInterrupt):
    """SIGTERM (``kill``, a scheduler's time limit), raised in the main thread as Ctrl-C's KeyboardInterrupt
    is: the commands' cleanup runs (a pool's workers are terminated) and a rerun resumes."""


_sigterm_received = False  # a library may catch the StopRequested and raise a plain KeyboardInterrupt (Ray's wait does)


def _raise_stop(signum: int, frame: object) -> None:
    global _sigterm_received
    _sigterm_received = True
    raise StopRequested(signum)


def _stacks_on_sigusr1() -> None:
    """``kill -USR1 PID`` prints every thread's stack to stderr: what a stuck run is doing."""
    try:
        faulthandler.register(signal.SIGUSR1, file=sys.stderr, all_threads=True)
    except (AttributeError, ValueError, OSError):  # no SIGUSR1 (Windows), or a stderr without a file (captured, a notebook)
        pass


def main(argv: Sequence[str] | None = None) -> int:
    pin_cpu_paths()  # before the commands' modules load torch: the same bits on any x86-64 machine
    _stacks_on_sigusr1()
    parser = build_parser()
    args = parser.parse_args(argv)
    global _sigterm_received
    _sigterm_received = False
    previous = signal.signal(signal.SIGTERM, _raise_stop)
    budget = os.environ.get(SCENE_BUDGET_VARIABLE)
    if getattr(args, "max_scenes", None) is not None:  # the workers a command starts inherit it
        os.environ[SCENE_BUDGET_VARIABLE] = str(args.max_scenes)
    try:
        return _run(args)
    finally:  # main() called in-process (tests, notebooks) leaves the handler and the environment as they were
        signal.signal(signal.SIGTERM, previous)
        if budget is None:
            os.environ.pop(SCENE_BUDGET_VARIABLE, None)
        else:
            os.environ[SCENE_BUDGET_VARIABLE] = budget


def _run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.func(args) or 0)
    except ValueError as err:
        print(f"assistive-marl: error: {err}", file=sys.stderr)
        return 2
    except ImportError as err:
        print(f"assistive-marl: error: {args.command} needs the train extra (pip install 'assistive-marl[train]'): {err}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        by = signal.SIGTERM if isinstance(err, StopRequested) or _sigterm_received else signal.SIGINT
        print(f"assistive-marl: {args.command} stopped by {by.name}; its workers were stopped, and the same command "
              "resumes from the last checkpoints", file=sys.stderr)
        return 128 + by


if __name__ == "__main__":
    sys.exit(main())
