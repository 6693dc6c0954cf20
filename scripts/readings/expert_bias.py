"""How the co-optimized experts fare with their own people biased as the trainer's ``human_action_bias``
biases them (docs/new-people-partners.md, candidate 26).

    python scripts/readings/expert_bias.py RESULTS --spec itch-d2 --sigmas 0.12,0.24 --scenes 32 --out F.json

RESULTS is a ``reproduce --preset protocol`` directory (its population draws). Per draw: the mean return
over ``--scenes`` scenes of the draw's train people (the scenes and their members seeded by the draw) of
the idle robot and of the experts, with the people unbiased and at each sigma (each episode's constant drawn
as in training); the experts' score at a sigma normalized by the unbiased idle robot and experts. Resumes:
draws already in ``--out`` are kept.
"""

from __future__ import annotations

import argparse
import logging
from typing import Any

import numpy as np

from readings_common import measured, protocol_people, start


def mean_return(population: Any, reference: str, sigma: float, scenes: int, seed: int) -> float:
    """Mean return of the reference robot over ``scenes`` scenes of the train people biased by ``sigma``."""
    from learners.references import reference_policy
    from learners.rollout import ScenePool, play_episode

    totals = np.zeros(scenes)
    with ScenePool(population, "train", scenes, seed=seed, expert_labels=False, human_action_bias=sigma) as pool:
        for env, part in pool.chunks():
            chunk = np.zeros(env.num_envs)

            def add(step: Any) -> None:
                chunk[:] += step.reward

            play_episode(env, reference_policy(reference), seed=seed, on_step=add)
            totals[part] = chunk
    return float(totals.mean())


def draw_reading(population: Any, sigmas: list[float], scenes: int, seed: int) -> dict[str, float]:
    """Idle robot's and experts' mean returns at sigma 0 and each of ``sigmas``; the experts' normalized scores."""
    reading = {f"{ref}@{sigma:g}": mean_return(population, ref, sigma, scenes, seed)
               for sigma in [0.0, *sigmas] for ref in ("zero", "expert")}
    floor, ceiling = reading["zero@0"], reading["expert@0"]
    for sigma in sigmas:
        reading[f"expert normalized@{sigma:g}"] = (reading[f"expert@{sigma:g}"] - floor) / (ceiling - floor)
    return reading


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results")
    parser.add_argument("--spec", required=True)
    parser.add_argument("--sigmas", default="0.12,0.24", help="comma-separated sigmas of the bias")
    parser.add_argument("--scenes", type=int, default=32, help="scenes per draw and sigma")
    parser.add_argument("--draws", type=int, default=10, help="the protocol's population draws read: 0..N-1")
    parser.add_argument("--out", required=True, help="JSON of the readings by draw (resumes)")
    args = parser.parse_args()
    start()
    from assistive_marl.files import write_json_atomic

    sigmas = [float(s) for s in args.sigmas.split(",")]
    found = measured(args.out)
    for draw in range(args.draws):
        if str(draw) not in found:
            own, _ = protocol_people(args.results, args.spec, draw)
            found[str(draw)] = draw_reading(own, sigmas, args.scenes, seed=draw)
            write_json_atomic(args.out, found, indent=1)
            logging.info("%s@%d done", args.spec, draw)
    for sigma in sigmas:
        values = [found[str(d)][f"expert normalized@{sigma:g}"] for d in range(args.draws)]
        print(f"sigma {sigma:g}: experts keep {np.mean(values):.3f} of their unbiased score "  # noqa: T201 (a script's output)
              f"(by draw {min(values):.3f} to {max(values):.3f})")


if __name__ == "__main__":
    main()
