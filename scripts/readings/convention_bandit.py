"""What choosing among the known conventions across episodes with a new person could keep (docs/new-people-reward.md).

    python scripts/readings/convention_bandit.py records/protocol/convention_ceiling-itch-d2-teacher.json --out F.json

A robot that meets each person for K consecutive episodes at one task, holds the 9 training draws' robots that
know the task (a ``tools/convention_ceiling.py --robots ... --load-as rma-teacher`` record: RMA's phase-1 policies
on the true task), and after each episode keeps its robot or switches by the return it saw. Simulated from the
record, not played: an episode's return with robot k and person m is drawn from the record's two measurements of
that pair (``choose`` and ``score``, each the mean of the record's episodes: less noisy than one episode, so the
rules read better here than they would play). For each OOD-person pair (robot draw i, people draw p = i + 1 mod n)
the robots are tried in the order own draw's first, then by transfer (the mean normalized score with the other
known draws' people, as ``transferable_strangers.py`` reading 1 ranks them), and the K episodes' mean return per
person is normalized by draw p's zero robot and own experts. Rules:

- ``satisfice-f``: keep the robot while the episode's return is at least its return with its own draw's people at
  the same condition (the record's ``self``, what its critic would predict) less a fraction f of that over the
  zero robot's; else the next robot (the last kept);
- ``explore-commit``: each robot once in that order, then the best seen.

(The record's own summary holds the ceiling, ``best per person``: the robot best with each person chosen before
meeting them.)

``keeps``: a reading over robot draw i's score with its own people (``self``), the 80 % target's ratio for a robot
that plays its own draw's robot with its own people.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from experiments.intervals import mean_interval
from transferable_strangers import people_normalized, transfer_scores

EPISODES = (1, 3, 5, 10, 20, 50)  #: consecutive episodes per person
FRACTIONS = (0.0, 0.1, 0.25)  #: the satisficing rules' slack, as a fraction of own-people return over the zero robot's
REPEATS = 20  #: simulations per pair (their mean is the pair's figure)


def robot_order(people: dict, robot_draw: int, people_draw: int) -> list[int]:
    """The robots a pair may hold (every draw but the people's), own draw first, then by transfer to the other known draws."""
    transfer = transfer_scores(people, people_draw)
    return [robot_draw] + sorted((k for k in transfer if k != robot_draw), key=lambda k: -transfer[k])


def play_rule(people: dict, p: int, order: list[int], episodes: int, rule: str, rng: np.random.Generator) -> np.ndarray:
    """Per person of draw ``p``: the mean return over ``episodes`` consecutive episodes under ``rule``."""
    record = people[str(p)]
    samples = {k: np.array([record["choose"][str(k)], record["score"][str(k)]], float) for k in order}  # [2, members]
    zero = np.asarray(record["zero"], float)
    members = len(zero)
    means = np.zeros(members)
    for m in range(members):
        returns, seen, arm = [], {}, 0
        for e in range(episodes):
            if rule == "explore-commit":
                robot = order[e] if e < len(order) else max(seen, key=seen.get)
            else:
                robot = order[arm]
            value = samples[robot][rng.integers(2), m]
            returns.append(value)
            seen.setdefault(robot, value)
            if rule.startswith("satisfice-"):
                fraction = float(rule.split("-", 1)[1])
                own = float(people[str(robot)]["self"][m])  # robot's return with its own people at this condition
                floor = own - fraction * max(own - zero[m], 0.0)
                if value < floor and arm < len(order) - 1:
                    arm += 1
        means[m] = np.mean(returns)
    return means


def readings(record: dict, seed: int = 0) -> dict:
    """Per rule and K: the mean over pairs, its 95 % t interval, and the same as kept of the own people's score."""
    people = record["people"]
    n = len(people)
    rng = np.random.default_rng(seed)
    rules = [f"satisfice-{f:g}" for f in FRACTIONS] + ["explore-commit"]
    out: dict = {"pairs": n, "repeats": REPEATS, "rules": {}}
    own_people = [people_normalized(people[str(i)], people[str(i)]["self"]) for i in range(n)]
    for rule in rules:
        for episodes in EPISODES:
            scores = []
            for i in range(n):
                p = (i + 1) % n
                order = robot_order(people, i, p)
                runs = [people_normalized(people[str(p)], play_rule(people, p, order, episodes, rule, rng)) for _ in range(REPEATS)]
                scores.append(float(np.mean(runs)))
            score, kept = mean_interval(np.array(scores)), mean_interval(np.array(scores) / np.array(own_people))
            out["rules"][f"{rule} K={episodes}"] = {"mean": score.estimate, "low": score.low, "high": score.high,
                                                    "keeps": kept.estimate, "keeps low": kept.low, "keeps high": kept.high}
    own = mean_interval(np.array(own_people))
    out["own people"] = {"mean": own.estimate, "low": own.low, "high": own.high}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("record", help="a tools/convention_ceiling.py record of the known draws' robots (with 'self')")
    parser.add_argument("--out", required=True, help="the figures (JSON)")
    args = parser.parse_args()
    with open(args.record, encoding="utf-8") as handle:
        record = json.load(handle)
    if any("self" not in people for people in record["people"].values()):
        raise SystemExit(f"{args.record}: no 'self' scores; record the robots with --robots")
    figures = {"record": args.record, **readings(record)}
    for name, value in figures["rules"].items():
        print(f"{name:26s} {value['mean']:.3f} [{value['low']:.3f}, {value['high']:.3f}]  keeps {value['keeps']:.2f}")  # noqa: T201
    with open(args.out, "w", encoding="utf-8") as handle:
        json.dump(figures, handle, indent=1)


if __name__ == "__main__":
    main()
