"""The most transferable known robot for strangers (docs/new-people-conventions.md): reading 1 from a
convention-ceiling record, reading 2 by evaluating candidate 14's jobs with that robot as their
strangers' member.

    python scripts/readings/transferable_strangers.py RESULTS --spec bathing --record records/protocol/convention_ceiling-bathing-rma.json --out F.json

Reading 1: for each OOD-person pair (robot draw i, people draw p = i + 1 mod n) the record's robot k != p
with the best mean normalized score with the people of the known draws j != k, p on the choosing
episodes, scored with draw p's people on the scoring episodes. Reading 2 (``--evaluate``): job i of row
``--row`` in RESULTS (a gate whose runs keep their weights) loaded, its strangers' member replaced by the
pick's RMA robot (``--robot`` formatted with the pick's draw), evaluated on the job's IND, OOD and
OOD-person splits with the protocol's episodes and the job's seed; normalized mean return against the
folder's zero robot and expert references. Reading 3 (``--fit-readers DIR``): as reading 2, with the
pick's phase-1 policy copied to ``DIR`` and read by a new adapter fitted there as ``rma-param`` with
``adapter_people="partners"`` on the people of job i's training draws (all but draw p; the pick's first).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os

import numpy as np
import torch

from experiments.pipeline import run_path
from learners.api import load_policy, read_run_info
from learners.evaluation import normalized_mean_return
from learners.mixed_draws import PopulationUnion
from learners.rma import RMAParam
from learners.trainer import copy_training
from readings_common import protocol_draw, protocol_job_people, protocol_job_scores


def people_normalized(people: dict, returns: list[float]) -> float:
    """A ceiling record's normalization: per-member returns against the people draw's zero robot and own experts."""
    return normalized_mean_return(*(np.asarray(r, float) for r in (returns, people["zero"], people["own"])))


def transfer_scores(people: dict, people_draw: int) -> dict[int, float]:
    """Per robot k of the draws but ``people_draw``: its mean normalized score with the other known draws' people
    (choosing episodes)."""
    known = [k for k in range(len(people)) if k != people_draw]
    return {k: float(np.mean([people_normalized(people[str(j)], people[str(j)]["choose"][str(k)]) for j in known if j != k]))
            for k in known}


def transferable_picks(record: dict) -> list[dict]:
    """Reading 1, per pair i: the pick, its transfer score on the known draws, and its score with draw p's people."""
    people = record["people"]
    n = len(people)
    pairs = []
    for i in range(n):
        p = (i + 1) % n
        transfer = transfer_scores(people, p)
        pick = max(transfer, key=transfer.get)
        pairs.append({"pair": i, "people": p, "pick": pick, "transfer": transfer[pick],
                      "with new people": people_normalized(people[str(p)], people[str(p)]["score"][str(pick)]),
                      "own robot with new people": people_normalized(people[str(p)], people[str(p)]["score"][str(i)])})
    return pairs


def fit_every_draw_reader(results: str, spec: str, pick_dir: str, pick: int, new_people: int, draws: int, target: str) -> str:
    """Reading 3's robot in ``target``: the pick's phase-1 policy, read by an adapter fitted with every training draw's people."""
    learner, _ = read_run_info(pick_dir)
    copy_training(pick_dir, target)  # phase 1 as it ran (a finished copy is kept)
    people = [pick] + [j for j in range(draws) if j not in (pick, new_people)]
    union = PopulationUnion([protocol_draw(results, spec, f"{spec}@{j}") for j in people])
    RMAParam(dataclasses.replace(learner.config, adapter_people="partners")).train(union, target)
    return target


def evaluate_swapped(results: str, spec: str, row: str, draw: int, robot_dir: str) -> dict[str, float]:
    """Reading 2 for job ``draw``: its gate with the strangers' member from ``robot_dir``, on the job's splits."""
    policy = load_policy(run_path(results, f"{spec}@{draw}", row, draw))
    policy.strangers = load_policy(robot_dir)
    return protocol_job_scores(protocol_job_people(results, spec, row, draw), draw, policy)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results")
    parser.add_argument("--spec", required=True)
    parser.add_argument("--record", required=True, help="a tools/convention_ceiling.py record of the known draws' robots")
    parser.add_argument("--row", default="rma-gate-both-a100-gru32")
    parser.add_argument("--robot", default="runs/{spec}@{draw}/rma-gate-both-a100-gru32-s{draw}/own",
                        help="the pick's robot, a run directory under RESULTS (formatted with spec and draw)")
    parser.add_argument("--fit-readers", default="", help="reading 3: fit the every-draw readers of the picks in this folder")
    parser.add_argument("--evaluate", default="", help="reading 2 on these jobs (comma-separated draws); empty: reading 1 only")
    parser.add_argument("--out", required=True, help="the figures (JSON)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    with open(args.record, encoding="utf-8") as handle:
        pairs = transferable_picks(json.load(handle))
    for pair in pairs:
        print(json.dumps(pair), flush=True)  # noqa: T201 (a script's output)
    figures: dict = {"record": args.record, "pairs": pairs, "evaluated": {}}
    for draw in (int(d) for d in args.evaluate.split(",") if d):
        robot = os.path.join(args.results, args.robot.format(spec=args.spec, draw=pairs[draw]["pick"]))
        if args.fit_readers:
            target = os.path.join(args.fit_readers, f"{args.spec}@{draw}-pick{pairs[draw]['pick']}")
            robot = fit_every_draw_reader(args.results, args.spec, robot, pairs[draw]["pick"], pairs[draw]["people"], len(pairs), target)
        figures["evaluated"][str(draw)] = {"robot": robot, **evaluate_swapped(args.results, args.spec, args.row, draw, robot)}
        print(draw, json.dumps(figures["evaluated"][str(draw)]), flush=True)  # noqa: T201
        with open(args.out, "w", encoding="utf-8") as handle:
            json.dump(figures, handle, indent=1)
    with open(args.out, "w", encoding="utf-8") as handle:
        json.dump(figures, handle, indent=1)


if __name__ == "__main__":
    main()
