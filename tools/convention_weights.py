"""Which convention a ``bayes`` robot's mixture posterior gives each draw's people.

``python tools/convention_weights.py RUN_DIR SPEC DRAW [DRAW ...]`` loads the trained ``bayes`` robot of
RUN_DIR (one with ``conventions`` > 1), plays one episode with each train member of each named draw of
SPEC (draw 0 the zoo's archive of SPEC, the others the zoo's ``SPEC@i``) and prints, per draw, the
posterior's convention weights at the episode's last step: their mean, how many people each convention
wins, and the mean top weight (docs/new-people.md). A mixture whose components found the draws gives
each draw's people their own convention; a collapsed one gives everyone the same.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
import torch


def main(run_dir: str, spec: str, draws: list[int]) -> None:
    from learners.api import load_policy
    from learners.rollout import play_scenes
    from populations.archive import Population
    from populations.zoo import zoo_path

    policy = load_policy(run_dir)
    features = policy.model.features
    if len(getattr(features, "belief_keys", ())) < 3:
        raise SystemExit(f"{run_dir}: expected a bayes robot with conventions > 1, got {type(policy.model).__name__} "
                         "without convention weights")
    for draw in draws:
        population = Population.load(zoo_path(spec if draw == 0 else f"{spec}@{draw}"))
        members = population.members("train")
        last: dict[int, torch.Tensor] = {}

        def on_step(step: Any, part: slice) -> None:  # each step's window replaces the one before: the episode's last stays
            last[part.start] = policy.inputs[0]

        play_scenes(population, members, policy, np.arange(len(members)), seed=0, on_step=on_step)
        with torch.no_grad():
            weights = features.belief(torch.cat([last[start] for start in sorted(last)]))[2].numpy()
        print(f"draw {draw}: {len(members)} people, mean weights {np.round(weights.mean(0), 3).tolist()}, "
              f"people per convention {np.bincount(weights.argmax(1), minlength=weights.shape[1]).tolist()}, "
              f"mean top weight {weights.max(1).mean():.3f}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="a bayes robot's convention weights for each draw's people")
    parser.add_argument("run_dir", help="the trained bayes robot's run directory (with checkpoints)")
    parser.add_argument("spec", help="a spec whose draws the zoo ships, e.g. itch-d2")
    parser.add_argument("draws", type=int, nargs="+", help="the draws whose train people to play with")
    args = parser.parse_args()
    main(args.run_dir, args.spec, args.draws)
