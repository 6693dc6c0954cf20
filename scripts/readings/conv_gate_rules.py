"""A ``conv-gate`` job of a protocol folder evaluated again, with its deployed rule and with its logits
counted only from a later step (the own member acting until then); and each member alone, and the best
member per person on the same episodes (an oracle). The reading of docs/new-people-conventions.md's
"Candidate 15 deployed".

    python scripts/readings/conv_gate_rules.py RESULTS --spec bathing --draw 0 --row conv-gate-c14 --from-steps 8,16 --out F.json

RESULTS is the ``reproduce --preset protocol`` folder that ran the job (its runs keep their weights). The
splits are the job's IND (its own draw's train people) and OOD-person (the next draw's train people), on
the job's evaluation episodes and seed, so the deployed rule gives the job's recorded figures again.
Normalized mean return against the zero robot and expert that the folder's reference jobs recorded.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np
import torch

from experiments.pipeline import EVALUATION, reference_returns, run_path
from learners.conv_gate import ConventionGatedPolicy, ConventionGateLearner
from learners.evaluation import member_evaluation, normalized_mean_return
from readings_common import protocol_draw

EPISODES = 2  #: the protocol's evaluation episodes per person


class CountingFrom(ConventionGatedPolicy):
    """The deployed rule with the logits counted only from step ``first`` on (0: every step after the first)."""

    def __init__(self, members, classifier, first: int) -> None:
        super().__init__(members, classifier)
        self.first = first

    def act(self, observation: np.ndarray) -> np.ndarray:
        if self.window is not None and observation.shape[0] == self.num_envs and 0 < self.pushed < self.first:
            self.window.push(torch.as_tensor(observation, dtype=torch.float32))  # the window moves on; no logit counted
            self.pushed += 1
            return np.stack([member.act(observation) for member in self.members])[0]  # every member sees the step
        return super().act(observation)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results")
    parser.add_argument("--spec", required=True)
    parser.add_argument("--draw", type=int, required=True)
    parser.add_argument("--row", default="conv-gate-c14")
    parser.add_argument("--from-steps", default="8,16", help="the later first steps to count logits from, comma-separated")
    parser.add_argument("--members", action="store_true", help="also each member alone and the oracle per person")
    parser.add_argument("--out", required=True, help="the figures (JSON)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    run = run_path(args.results, f"{args.spec}@{args.draw}", args.row, args.draw)
    with open(os.path.join(run, EVALUATION), encoding="utf-8") as handle:
        recorded = json.load(handle)
    gate = ConventionGateLearner.load(run)
    figures: dict = {"run": run, "episodes": EPISODES, "seed": args.draw}
    for split, draw_name in (("IND", f"{args.spec}@{args.draw}"), ("OOD-person", recorded["person_draw"])):
        people = protocol_draw(args.results, args.spec, draw_name)
        references = reference_returns(args.results, draw_name, "train")
        score = lambda returns: float(normalized_mean_return(np.asarray(returns), references["zero"], references["expert"]))  # noqa: E731
        members = people.members("train")
        out = {}
        for first in (0, *map(int, args.from_steps.split(","))):
            policy = CountingFrom(gate.members, gate.classifier, first)
            out[f"from step {first}" if first else "as deployed"] = score(member_evaluation(people, members, policy, EPISODES, seed=args.draw).returns)
        if args.members:
            alone = np.stack([member_evaluation(people, members, member, EPISODES, seed=args.draw).returns for member in gate.members])
            out["members"] = [score(returns) for returns in alone]
            out["oracle per person"] = score(alone.max(0))
        figures[split] = out
        print(split, json.dumps(out), flush=True)  # noqa: T201 (a script's output)
    with open(args.out, "w", encoding="utf-8") as handle:
        json.dump(figures, handle, indent=1)


if __name__ == "__main__":
    main()
