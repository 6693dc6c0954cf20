"""How much the co-optimization draws of one spec disagree on the same states: their experts (the BC
labels a robot trained with partners gets) and their humans.

``python tools/draw_disagreement.py SPEC [--draws N] [--seed S]`` plays one episode with each train
person of draw 0 (the zoo's SPEC), the robot being draw 0's own expert (the states a good robot of
that draw visits). On every step, every draw 0..N-1 (the zoo's ``SPEC@i``) is asked what its expert and
its human would do there, each draw's member of the same condition (task and action penalty). It
prints, averaged over the states:

- the variance across draws of the expert's action, summed over the action's dimensions: the BC error
  that the best robot blind to the draw reaches on these states even knowing the task (it predicts the
  draws' mean), beside the variance of draw 0's expert over the states (how much the action moves at
  all) and the squared distance from draw 0's expert to the other draws' mean;
- the same for the humans' actions on the same human observations.

docs/new-people.md reads it against the BC error of the GRU trained with partners.
"""

from __future__ import annotations

import argparse
from typing import Any, Callable

import numpy as np


class _Probe:
    """Draw 0's people and experts, which also ask every draw's expert and human, on each state they
    are called on, what they would do (kept in ``expert_rows`` and ``human_rows``: [draws, rows, dim])."""

    def __init__(self, draws: list[Any]) -> None:
        from learners.mixed_draws import BorrowedExperts

        self.base = draws[0]
        self.env_id, self.spec = self.base.env_id, self.base.spec
        self._borrowed = [BorrowedExperts(self.base, draw) for draw in draws]  # each draw's member of a condition
        self.expert_rows: list[np.ndarray] = []
        self.human_rows: list[np.ndarray] = []

    def members(self, split: str | None = None) -> list[Any]:
        return self.base.members(split)

    def _asking_every_draw(self, member: Any, role: str, rows: list[np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
        policies = [getattr(borrowed.experts, role)(borrowed.match(member)) for borrowed in self._borrowed]

        def act(obs: np.ndarray) -> np.ndarray:
            actions = np.stack([np.asarray(policy(obs), dtype=np.float64) for policy in policies])
            real = np.asarray(obs).any(axis=1)  # policies compute on row blocks padded with zeros (learners.rl.rows)
            rows.append(actions[:, real])
            return actions[0]

        return act

    def expert(self, member: Any) -> Callable[[np.ndarray], np.ndarray]:
        return self._asking_every_draw(member, "expert", self.expert_rows)

    def human(self, member: Any) -> Callable[[np.ndarray], np.ndarray]:
        return self._asking_every_draw(member, "human", self.human_rows)


def disagreement(rows: list[np.ndarray]) -> dict[str, float]:
    """From [draws, rows, dim] blocks: the mean over rows of the across-draw variance (summed over dims),
    the variance of draw 0's action over the rows, and draw 0's squared distance to the others' mean."""
    actions = np.concatenate(rows, axis=1)  # [draws, rows, dim]
    own, others = actions[0], actions[1:].mean(0)
    return {"across draws": float(actions.var(0).sum(-1).mean()),
            "draw 0 over states": float(own.var(0).sum()),
            "draw 0 to the others' mean": float(((own - others) ** 2).sum(-1).mean()),
            "states": int(actions.shape[1])}


def main(spec: str, draws: int, seed: int) -> dict[str, dict[str, float]]:
    from learners.references import reference_policy
    from learners.rollout import play_scenes
    from populations.archive import Population
    from populations.zoo import zoo_path

    probe = _Probe([Population.load(zoo_path(spec if i == 0 else f"{spec}@{i}")) for i in range(draws)])
    members = probe.members("train")
    play_scenes(probe, members, reference_policy("expert"), np.arange(len(members)), seed=seed)
    return {"experts": disagreement(probe.expert_rows), "humans": disagreement(probe.human_rows)}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="how much the draws' experts and humans disagree on the same states")
    parser.add_argument("spec", help="a spec whose draws the zoo ships, e.g. itch-d2")
    parser.add_argument("--draws", type=int, default=10, help="draws 0..N-1 to ask (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="the episodes' seed")
    args = parser.parse_args()
    for role, figures in main(args.spec, args.draws, args.seed).items():
        print(role + ": " + ", ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}" for k, v in figures.items()))
