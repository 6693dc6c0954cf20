"""What a robot that picks the best known convention for each new person could keep (the 80 % target).

``python tools/convention_ceiling.py SPEC DRAWS OUT.json [--populations DIR]`` plays, for every draw j
of the spec (draw 0 the zoo's archive, the others the zoo's ``SPEC@i`` or ``DIR/SPEC@i``), the
co-optimized experts of every other draw k with draw j's train people (each member matched on its
condition, as ``tools/borrowed_experts.py`` does), twice: with episode seed 0 to choose and seed 1 to
score, so a choice is never scored on the episodes it was made on. It then reads, for each OOD-person
pair of the protocol (robot draw i, people draw j = i + 1 mod n: the robot may hold the conventions of
every draw but j), normalized by draw j's zero robot and own experts on the seed-1 episodes:

- ``own``: draw i's experts (what ``borrowed_experts.py --next`` measures);
- ``mean``: the mean over the n - 1 known draws (a convention picked blindly);
- ``best draw``: the draw whose experts scored most with draw j's people on the choosing episodes;
- ``best per person``: for each person, the draw whose expert scored most with that person on the
  choosing episodes: a bound on any robot that knows the task and picks, person by person, the
  best of the conventions it met in training (a robot that reads the person must also infer both).

Where ``best per person`` is below 0.8 of the own experts' score, no robot made of the training
draws' conventions meets the target with those people.

``--robots TEMPLATE`` plays trained robots instead of the experts: draw k's robot is the run directory
``TEMPLATE.format(draw=k)`` (a protocol job trained with draw k's people, e.g.
``RUN/runs/itch-d2@{draw}/rma-param-a100-s{draw}``), which must read the task itself. Each robot also
plays with its own draw's people (``self``), and the summary adds ``keeps``: per pair, ``best per
person`` over robot draw i's score with its own people, the target's ratio for a robot that would act
as draw i's robot with its own people and as the best known draw's with new people. ``--load-as
LEARNER`` loads each run directory as that learner's (``rma-teacher``: an ``rma-param`` run's policy
on the true task, a bound on its readers) instead of its own.

The figures go to OUT.json after each people draw (atomically), and a killed run resumes from the
draws already there.
"""

from __future__ import annotations

import argparse
import logging
import os
import time
from typing import Any

import numpy as np

CHOOSE_SEED, SCORE_SEED = 0, 1
logger = logging.getLogger("convention_ceiling")


def people_normalized(people: dict[str, Any], returns: Any) -> float:
    """Per-member returns with a people draw, normalized by that draw's zero robot (0) and own experts (1)."""
    from learners.evaluation import normalized_mean_return

    return normalized_mean_return(*(np.asarray(r, float) for r in (returns, people["zero"], people["own"])))


def ceiling(people: dict[str, Any], robot_draw: int) -> dict[str, float]:
    """The four readings of one OOD-person pair from one people draw's returns: ``people`` holds
    ``zero`` and ``own`` (that draw's zero robot and own experts, per member, scoring episodes) and
    ``choose`` / ``score``: {str(k): per-member returns of draw k's experts} on the two episode seeds."""
    known = sorted(people["score"], key=int)
    choose = np.array([people["choose"][k] for k in known], float)  # [draws, members]
    score = np.array([people["score"][k] for k in known], float)

    best_draw = int(np.argmax([people_normalized(people, row) for row in choose]))
    per_person = score[np.argmax(choose, axis=0), np.arange(score.shape[1])]
    return {"own": people_normalized(people, score[known.index(str(robot_draw))]),
            "mean": float(np.mean([people_normalized(people, row) for row in score])),
            "best draw": people_normalized(people, score[best_draw]),
            "best per person": people_normalized(people, per_person)}


def own_people_score(people: dict[str, Any]) -> float:
    """A people draw's own robot with them (``self``), normalized as :func:`ceiling`'s readings."""
    return people_normalized(people, people["self"])


def summary(figures: dict[str, Any], draws: int) -> dict[str, dict[str, float]]:
    """Per reading: the mean over the OOD-person pairs (i, i + 1 mod n) and its 95 % t interval."""
    from experiments.intervals import mean_interval

    pairs = [ceiling(figures[str((i + 1) % draws)], i) for i in range(draws)]
    if all("self" in figures[str(i)] for i in range(draws)):
        for i, pair in enumerate(pairs):
            pair["own people"] = own_people_score(figures[str(i)])
            pair["keeps"] = pair["best per person"] / pair["own people"]
    out = {}
    for reading in pairs[0]:
        estimate = mean_interval(np.array([pair[reading] for pair in pairs]))
        out[reading] = {"mean": estimate.estimate, "low": estimate.low, "high": estimate.high}
    return out


def load_robot(run_dir: str, load_as: str | None = None) -> Any:
    """A run directory's trained policy, as its own learner's or as ``load_as``'s."""
    from learners.api import get_learner, load_policy

    if load_as is None:
        return load_policy(run_dir)
    if get_learner(load_as) is None:
        raise SystemExit(f"--load-as: no learner {load_as!r} is registered")
    return get_learner(load_as).load(run_dir)


def people_draw_returns(populations: dict[int, Any], people: int, episodes: int, robots: str | None = None,
                        load_as: str | None = None) -> dict[str, Any]:
    """Draw ``people``'s zero robot, own experts and every other draw's experts (or, with ``robots``, robots:
    see the module's doc) with its train people."""
    from learners.evaluation import member_returns
    from learners.mixed_draws import BorrowedExperts

    own_draw = populations[people]
    members = own_draw.members("train")
    record: dict[str, Any] = {"members": [m.id for m in members], "choose": {}, "score": {}}
    record["zero"] = member_returns(own_draw, members, "zero", episodes, SCORE_SEED).tolist()
    record["own"] = member_returns(own_draw, members, "expert", episodes, SCORE_SEED).tolist()
    if robots is not None:
        record["self"] = member_returns(own_draw, members, load_robot(robots.format(draw=people), load_as), episodes, SCORE_SEED).tolist()
    for k in populations:
        if k == people:
            continue
        for what, seed in (("choose", CHOOSE_SEED), ("score", SCORE_SEED)):
            if robots is None:
                returns = member_returns(BorrowedExperts(own_draw, populations[k]), members, "expert", episodes, seed)
            else:
                returns = member_returns(own_draw, members, load_robot(robots.format(draw=k), load_as), episodes, seed)
            record[what][str(k)] = returns.tolist()
    return record


def main(spec: str, draws: int, out: str, directory: str | None = None, episodes: int = 2,
         robots: str | None = None, load_as: str | None = None) -> dict[str, Any]:
    import json

    from assistive_marl.files import write_json_atomic
    from populations.archive import Population
    from populations.zoo import zoo_path

    def path(i: int) -> str:
        if i == 0:
            return zoo_path(spec)
        return os.path.join(directory, f"{spec}@{i}") if directory else zoo_path(f"{spec}@{i}")

    record = {"spec": spec, "draws": draws, "episodes": episodes, "robots": robots, "load_as": load_as, "people": {}}
    if os.path.exists(out):
        with open(out) as file:
            record = json.load(file)
    held = (record["spec"], record["draws"], record["episodes"], record.get("robots"), record.get("load_as"))
    if held != (spec, draws, episodes, robots, load_as):
        raise SystemExit(f"{out}: holds (spec, draws, episodes, robots, load_as) {held}; expected "
                         f"{(spec, draws, episodes, robots, load_as)} "
                         "(another file, or remove it)")
    populations = {i: Population.load(path(i)) for i in range(draws)}
    for people in range(draws):
        if str(people) in record["people"]:
            continue
        started = time.perf_counter()
        record["people"][str(people)] = people_draw_returns(populations, people, episodes, robots, load_as)
        record["people"][str(people)]["seconds"] = round(time.perf_counter() - started, 1)
        write_json_atomic(out, record)  # a killed run keeps every finished people draw
        logger.info("draw %d's people: %.0f s", people, record["people"][str(people)]["seconds"])
    record["summary"] = summary(record["people"], draws)
    write_json_atomic(out, record)
    return record


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    parser = argparse.ArgumentParser(description="the best known convention per new person: the 80 % target's ceiling")
    parser.add_argument("spec", help="a spec with population draws, e.g. itch-d2")
    parser.add_argument("draws", type=int, help="draws 0 .. DRAWS - 1")
    parser.add_argument("out", help="where the figures go (JSON; a run resumes from it)")
    parser.add_argument("--populations", default=None, metavar="DIR", help="read draws 1 .. DRAWS - 1 from DIR/SPEC@i, not the zoo")
    parser.add_argument("--episodes", type=int, default=2, help="episodes per person and robot on each seed")
    parser.add_argument("--robots", default=None, metavar="TEMPLATE",
                        help="trained robots instead of the experts: draw k's is the run directory TEMPLATE.format(draw=k)")
    parser.add_argument("--load-as", default=None, metavar="LEARNER", help="with --robots: load each run as this learner's")
    args = parser.parse_args()
    for reading, figure in main(args.spec, args.draws, args.out, args.populations, args.episodes, args.robots,
                                args.load_as)["summary"].items():
        logger.info("%s: %.3f [%.3f, %.3f]", reading, figure["mean"], figure["low"], figure["high"])
