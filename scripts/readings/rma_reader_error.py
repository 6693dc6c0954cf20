"""How well RMA's readers read the task: phi(window) against the teacher's z = mu(e) per split, on the
protocol's trained runs (docs/new-people-rma-readers.md, candidate 9).

    python scripts/readings/rma_reader_error.py RESULTS --spec reacher-far --rows rma-param-a100,rma-adapter-partners-a100 --draws 0,1,2

RESULTS is a ``reproduce --preset protocol`` directory whose jobs kept their weights (not an export
with ``--no-weights``). For each draw and row, the reader rolls out as deployed (its own z and
actions, one episode of ``--scenes`` scenes) with three groups of people: IND (the draw's train
members), OOD-task (its test members, at held-out task values) and OOD-person (the next draw's train
members). Prints per split the mean squared error ||phi - mu(e)||^2 over every step and over the
episode's second half, the norm of the second half's mean error (bias), and the slope of phi on mu(e)
about the trained range's mean z (below 1: z pulled toward what the reader met in training).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from experiments.cli import draw_list
from readings_common import PROTOCOL_SPLITS, over_chunks, protocol_people, start


def reader_steps(policy, population, split: str, scenes: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(phi(window), mu(e)), each [scenes, steps, latent], of the deployed reader's episode with ``split``'s people."""
    import torch

    from learners.rma import _StudentRollout
    from learners.rollout import play_episode

    student = _StudentRollout(policy.model)

    def play(env) -> tuple[torch.Tensor, torch.Tensor]:
        student.windows, student.targets = [], []
        play_episode(env, student, seed=seed, on_step=student.keep)
        return torch.stack(student.windows, 1), torch.stack(student.targets, 1)

    windows, targets = zip(*over_chunks(population, split, scenes, play))
    window, target = torch.cat(windows), torch.cat(targets)
    with torch.no_grad():
        read = policy.model.adapter(window.flatten(0, 1)).reshape(target.shape)
    return read.numpy(), target.numpy()


def second_half(steps: np.ndarray) -> np.ndarray:
    """[scenes, steps, latent] -> the episode's second half, [scenes * steps / 2, latent]."""
    return steps[:, steps.shape[1] // 2:].reshape(-1, steps.shape[-1])


def reading(read: np.ndarray, target: np.ndarray, trained_mean: np.ndarray | None) -> dict[str, float]:
    """The errors of ``read`` against ``target`` ([scenes, steps, latent]); the slope about ``trained_mean``
    (None: about the target's own second-half mean)."""
    late_read, late_target = second_half(read), second_half(target)
    centre = late_target.mean(0) if trained_mean is None else trained_mean
    about_target, about_read = late_target - centre, late_read - centre
    return {"error": float(((read - target) ** 2).sum(-1).mean()), "error_late": float(((late_read - late_target) ** 2).sum(-1).mean()),
            "bias": float(np.linalg.norm((late_read - late_target).mean(0))),
            "slope": float((about_target * about_read).sum() / (about_target * about_target).sum())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results")
    parser.add_argument("--spec", required=True, help="a protocol setting, e.g. reacher-far")
    parser.add_argument("--rows", required=True, help="comma-separated rma-param rows of the preset")
    parser.add_argument("--draws", type=draw_list, default=(0, 1, 2), help="comma-separated replicates (population draws)")
    parser.add_argument("--scenes", type=int, default=32, help="scenes of the one episode each reader plays per split")
    parser.add_argument("--json", help="also write every reading to this file")
    args = parser.parse_args()
    start()
    from learners.rma import RMAParam

    out: dict[str, dict[str, dict[str, float]]] = {}
    for draw in args.draws:
        people = protocol_people(args.results, args.spec, draw)
        for row in args.rows.split(","):
            policy = RMAParam.load(os.path.join(args.results, "runs", f"{args.spec}@{draw}", f"{row}-s{draw}"))
            readings, trained_mean = {}, None
            for name, offset, split in PROTOCOL_SPLITS:
                read, target = reader_steps(policy, people[offset], split, args.scenes, seed=7)
                readings[name] = reading(read, target, trained_mean)
                if trained_mean is None:
                    trained_mean = second_half(target).mean(0)  # IND's: the trained range
            out[f"{args.spec}@{draw}/{row}"] = readings
            sys.stdout.write(f"{args.spec}@{draw} {row}: " + " | ".join(
                f"{name} error {r['error']:.3f} (2nd half {r['error_late']:.3f}) bias {r['bias']:.2f} slope {r['slope']:.2f}"
                for name, r in readings.items()) + "\n")
            sys.stdout.flush()
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(out, handle, indent=1)


if __name__ == "__main__":
    main()
