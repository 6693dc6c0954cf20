"""Which member a trained gate lets act, per split, on the protocol's runs (docs/new-people-rma-readers.md).

    python scripts/readings/gate_choices.py RESULTS --spec reacher-far --row rma-gate-a100 --draws 0,1,2

RESULTS is a ``reproduce --preset protocol`` directory whose jobs kept their weights. For each draw,
the gate plays one episode of ``--scenes`` scenes with IND (the draw's train members), OOD-task (its
test members) and OOD-person (the next draw's train members) people, and prints the share of steps,
and of scenes at the last step, where the own member acts (:func:`chosen`: the gate's own rule, or its latent
at or above 0.5, the default threshold).
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from experiments.cli import draw_list
from readings_common import PROTOCOL_SPLITS, over_chunks, protocol_people, start


def chosen(policy) -> np.ndarray:
    """[scenes]: whether the own member acts next: a gate's own rule where it has one (``familiar``), else its latent
    (the probability that the own member scores more, or that the person is one of its own) at or above 0.5."""
    familiar = getattr(policy, "familiar", None)
    return familiar().copy() if familiar is not None else policy.latent()[:, 0] >= 0.5


def own_shares(policy, population, split: str, scenes: int, seed: int) -> tuple[float, float]:
    """(share of steps, share of scenes at the last step) where the gate's own member acts."""
    from learners.rollout import play_episode

    def play(env) -> np.ndarray:
        steps: list[np.ndarray] = []
        play_episode(env, policy, seed=seed, on_step=lambda step: steps.append(chosen(policy)))
        return np.stack(steps, 1)

    own = np.concatenate(over_chunks(population, split, scenes, play))  # [scenes, steps]
    return float(own.mean()), float(own[:, -1].mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results")
    parser.add_argument("--spec", required=True, help="a protocol setting, e.g. reacher-far")
    parser.add_argument("--row", required=True, help="a gate row of the preset (gate-return, rma-gate, rma-gate-a100)")
    parser.add_argument("--draws", type=draw_list, default=(0, 1, 2), help="comma-separated replicates (population draws)")
    parser.add_argument("--scenes", type=int, default=32, help="scenes of the one episode the gate plays per split")
    args = parser.parse_args()
    start()
    from learners.api import load_policy

    for draw in args.draws:
        people = protocol_people(args.results, args.spec, draw)
        policy = load_policy(os.path.join(args.results, "runs", f"{args.spec}@{draw}", f"{args.row}-s{draw}"))
        shares = {name: own_shares(policy, people[offset], split, args.scenes, seed=7) for name, offset, split in PROTOCOL_SPLITS}
        print(f"{args.spec}@{draw} {args.row}: " + " | ".join(
            f"{name} own member {steps:.2f} of steps, {last:.2f} of scenes at the end" for name, (steps, last) in shares.items()),
            flush=True)


if __name__ == "__main__":
    main()
