"""Record a scripted ``play`` session headless as a GIF: the "person" holds the keys a script says, the
robot of a run assists, and each frame carries the line the GUI would show (episode, step, reward,
the robot's latent, its online shift, its prediction of the person's next action).

    python scripts/readings/play_gif.py RUN --population zoo:reacher --member p0.5-s0/c048 --keys a:22,-:78 \\
        --episodes 2 --adapter online-offset --out docs/img/play-online.gif

``--keys``: comma-separated ``KEYS:STEPS`` (``-`` holds nothing), repeated every episode.
"""

from __future__ import annotations

import argparse
import sys


def key_script(text: str) -> list[set[str]]:
    """``a:22,-:78`` as 22 presses of {"a"} then 78 of nothing."""
    presses: list[set[str]] = []
    for part in text.split(","):
        keys, _, count = part.partition(":")
        if not count.isdigit():
            raise ValueError(f"--keys {part!r}: expected KEYS:STEPS, e.g. a:22 or -:78")
        presses += [set() if keys == "-" else set(keys)] * int(count)
    return presses


def main(argv: list[str] | None = None) -> int:
    from readings_common import start

    start()
    import numpy as np
    from PIL import Image, ImageDraw

    import assistive_marl
    from experiments.cli import adapter_plan
    from experiments.play import ScriptedKeys, describe, find_member, play, with_adapters
    from learners.api import read_run_info
    from populations.archive import Population

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run")
    parser.add_argument("--population", required=True)
    parser.add_argument("--member", required=True)
    parser.add_argument("--keys", required=True, help="KEYS:STEPS,... per episode")
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--adapter", action="append", default=[], help="e.g. online-offset (as play's)")
    parser.add_argument("--set", action="append", default=[], metavar="ADAPTER.KEY=VALUE")
    parser.add_argument("--fps", type=float, default=10.0)
    parser.add_argument("--every", type=int, default=2, help="keep every n-th frame")
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.every < 1:
        raise ValueError(f"--episodes and --every: expected ints >= 1, got {args.episodes} and {args.every}")
    learner, _ = read_run_info(args.run)
    policy = type(learner).load(args.run)
    plan = adapter_plan(args.adapter, args.set, learner, policy, args.run)
    population = Population.load(args.population)
    member = find_member(population, args.member)
    policy, adapt = with_adapters(policy, learner, plan, population)
    presses = key_script(args.keys)
    probe = assistive_marl.make(population.env_id)
    horizon = probe.unwrapped.max_steps
    probe.close()
    if len(presses) != horizon:
        raise ValueError(f"--keys: {len(presses)} steps an episode; the env's episodes last {horizon}")
    frames: list = []
    steps = play(population.env_id, policy, ScriptedKeys(presses * args.episodes), episodes=args.episodes,
                 adapt=adapt, condition=member.condition, seed=0, render_mode="rgb_array", frames=frames)
    images = []
    for step, frame in list(zip(steps, frames))[:: args.every]:
        image = Image.fromarray(np.asarray(frame)[..., :3]).resize((480, 360))
        line = describe(step).split("   predicted")[0]
        ImageDraw.Draw(image).text((6, 4), line.replace("   z ", "\nz "), fill=(0, 0, 0))
        images.append(image.quantize(colors=64))
    images[0].save(args.out, save_all=True, append_images=images[1:], duration=int(1000 * args.every / args.fps), loop=0)
    returns: dict[int, float] = {}
    for step in steps:
        returns[step.episode] = returns.get(step.episode, 0.0) + step.reward
    sys.stdout.write(f"{len(images)} frames to {args.out}; episode returns "
                     + ", ".join(f"{k}: {v:.1f}" for k, v in returns.items()) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
