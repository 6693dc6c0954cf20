"""Whether blended partners help the every-draw reader: a gate job's strangers' adapter fitted again (the same
phase 1, seed and knobs) with the union's people and as many blends, each a training person's action mixed with
another draw's person's at the same condition, a' = alpha a + (1 - alpha) b, alpha uniform in [LOW, HIGH];
then both adapters on the job's splits (docs/new-people-motion.md).

    python scripts/readings/blended_partners.py RESULTS --row rma-gate-both-a100-transfer-fold-c16 --draws 0,1 \\
        --alpha -0.5,1.5 --out /tmp/blends

``--alpha 0,1 --plain`` fits with the union's people alone (the job's own adapter again, to the digit).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys

import numpy as np

from experiments.cli import draw_list
from readings_common import protocol_draw, protocol_job_people, protocol_job_scores, start


class Blend:
    """A person acting alpha a + (1 - alpha) b of two frozen humans' actions (clipped to [-1, 1])."""

    def __init__(self, a, b, alpha: float) -> None:
        self.a, self.b, self.alpha = a, b, alpha

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        return np.clip(self.alpha * self.a(observation) + (1 - self.alpha) * self.b(observation), -1, 1)


class BlendedUnion:
    """A union's train people and, per person, one blend with a person of another draw at the same condition."""

    def __init__(self, union, low: float, high: float, rng: np.random.Generator) -> None:
        from learners.mixed_draws import condition_key
        from populations.archive import Member

        self.union, self.env_id, self.spec = union, union.env_id, union.spec
        base = union.members("train")
        by_condition: dict[str, list] = {}
        for member in base:
            by_condition.setdefault(condition_key(member.condition), []).append(member)
        self._blends: dict[str, tuple] = {}
        blends = []
        for i, member in enumerate(base):
            others = [o for o in by_condition[condition_key(member.condition)] if union.draw_index(o) != union.draw_index(member)]
            other = others[int(rng.integers(len(others)))]
            blend = Member(f"blend-{i}", f"blend-{i}", "train", dict(member.condition))
            self._blends[blend.id] = (Blend(union.human(member), union.human(other), float(rng.uniform(low, high))),
                                      union.expert(member))
            blends.append(blend)
        self._members = base + blends

    def members(self, split=None):
        return [m for m in self._members if split is None or m.split == split]

    def human(self, member):
        return self._blends[member.id][0] if member.id in self._blends else self.union.human(member)

    def expert(self, member):
        return self._blends[member.id][1] if member.id in self._blends else self.union.expert(member)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results")
    parser.add_argument("--spec", default="reacher-far")
    parser.add_argument("--row", required=True, help="a gate row whose strangers' member is transferable")
    parser.add_argument("--draws", type=draw_list, default=(0, 1))
    parser.add_argument("--alpha", default="-0.5,1.5", help="LOW,HIGH of the blends' weight")
    parser.add_argument("--plain", action="store_true", help="fit with the union's people alone (no blends)")
    parser.add_argument("--out", required=True, help="folder of the refitted members")
    args = parser.parse_args()
    start()
    from learners.mixed_draws import PopulationUnion
    from learners.rma import RMAConfig, RMAParam, RMATeacher, train_adapter

    low, high = (float(v) for v in args.alpha.split(","))
    for draw in args.draws:
        job = os.path.join(args.results, "runs", f"{args.spec}@{draw}", f"{args.row}-s{draw}")
        with open(os.path.join(job, "evaluation.json"), encoding="utf-8") as handle:
            person_draw = int(json.load(handle)["person_draw"].split("@")[1])
        with open(os.path.join(job, "transfer.json"), encoding="utf-8") as handle:
            pick = json.load(handle)["pick"]
        draws = [draw] + [d for d in range(10) if d not in (draw, person_draw)]
        populations = [protocol_draw(args.results, args.spec, f"{args.spec}@{d}") for d in draws]
        union = PopulationUnion([populations[pick]] + [p for i, p in enumerate(populations) if i != pick])  # as the job's
        out = os.path.join(args.out, f"{args.spec}@{draw}")
        shutil.rmtree(out, ignore_errors=True)
        shutil.copytree(os.path.join(job, "strangers"), out)
        shutil.rmtree(os.path.join(out, "adapter"))
        os.remove(os.path.join(out, "adapter_log.csv"))
        with open(os.path.join(out, "learner.json"), encoding="utf-8") as handle:
            config = RMAConfig(**json.load(handle)["config"])
        people = union if args.plain else BlendedUnion(union, low, high, np.random.default_rng(draw))
        train_adapter(RMAParam(config), RMATeacher.load(out).model, people, out)
        splits = protocol_job_people(args.results, args.spec, args.row, draw)
        scores = {"refit": protocol_job_scores(splits, draw, RMAParam.load(out)),
                  "job": protocol_job_scores(splits, draw, RMAParam.load(os.path.join(job, "strangers")))}
        sys.stdout.write(f"{args.spec}@{draw}: " + json.dumps(scores) + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
