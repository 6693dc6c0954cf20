"""What the reading tools (``adaptation_readings``, ``latent_headroom``, ``online_readings``) share: the
start of a run (the CPU paths pinned before torch loads, one thread, logging), a results directory's
population (the one ``reproduce`` built there), and the resumable JSON of what was measured so far."""

from __future__ import annotations

import argparse
import json
import logging
import os
from typing import Any, Callable, TypeVar

T = TypeVar("T")


def start() -> None:
    """Pin the math libraries' CPU paths (before torch loads), compute on one thread, log at INFO."""
    from assistive_marl.determinism import pin_cpu_paths

    pin_cpu_paths()
    import torch

    torch.set_num_threads(1)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")


def results_population(results: str, spec: str) -> Any:
    """The population ``reproduce`` built for ``spec`` in the results directory ``results``."""
    from populations.archive import Population

    return Population.load(os.path.join(results, "populations", spec))


#: the people a protocol replicate is read with: (split name, offset of their draw from its own, archive split)
PROTOCOL_SPLITS = (("IND", 0, "train"), ("OOD-task", 0, "test"), ("OOD-person", 1, "train"))


def protocol_people(results: str, spec: str, draw: int) -> tuple[Any, Any]:
    """(its own draw's population, the next draw's: its new people) of a ``reproduce --preset protocol`` replicate."""
    from experiments.presets import PRESETS, preset_populations
    from populations.archive import Population

    protocol = PRESETS["protocol"]
    archives = preset_populations(protocol, (spec,), results)
    return tuple(Population.load(archives[f"{spec}@{(draw + offset) % len(protocol.seeds)}"]) for offset in (0, 1))


def protocol_draw(results: str, spec: str, draw_name: str) -> Any:
    """The population of the draw ``draw_name`` (``SPEC@i``) of a ``reproduce --preset protocol`` folder."""
    from experiments.presets import PRESETS, preset_populations
    from populations.archive import Population

    return Population.load(preset_populations(PRESETS["protocol"], (spec,), results)[draw_name])


def over_chunks(population: Any, split: str, scenes: int, play: Callable[[Any], T]) -> list[T]:
    """``play(env)`` on each chunk of a pool of ``scenes`` scenes with ``split``'s people (the pool closed after)."""
    from learners.rollout import ScenePool

    pool = ScenePool(population, split, scenes, expert_labels=False)
    try:
        return [play(env) for env, _ in pool.chunks()]
    finally:
        pool.close()


def measured(out: str) -> dict[str, Any]:
    """What an earlier invocation wrote to ``out`` (a tool resumes from it), or nothing."""
    if not os.path.isfile(out):
        return {}
    with open(out, encoding="utf-8") as handle:
        return json.load(handle)


def reading_parser(doc: str, *, episodes: int, episodes_help: str, split: bool = True) -> argparse.ArgumentParser:
    """The arguments every reading takes: RESULTS, ``--spec``, ``--episodes``, ``--out`` (the resumable
    JSON) and, with ``split``, ``--split`` (the humans read: test or train)."""
    parser = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    parser.add_argument("results")
    parser.add_argument("--spec", required=True)
    if split:
        parser.add_argument("--split", default="test", choices=("test", "train"))
    parser.add_argument("--episodes", type=int, default=episodes, help=episodes_help)
    parser.add_argument("--out", required=True, help="JSON of every run's readings (resumes: runs already there are kept)")
    return parser


def measure_palm_runs(results: str, spec: str, out: str, measure: Callable[[str], dict[str, Any]],
                      reading: dict[str, Any] | None = None) -> dict[str, Any]:
    """``measure(run_dir)`` for every PALM run of the results directory not yet in ``out``, each written
    to ``out`` (whole or not at all) as it finishes; returns every run's readings by run name.
    ``reading`` (what was asked: split, episodes, ...) is stored with each run's, and a resumed ``out``
    whose runs were read otherwise is refused rather than mixed in."""
    from assistive_marl.files import write_json_atomic
    from experiments.pipeline import learner_runs

    found = measured(out)
    for name, entry in found.items():
        if reading is not None and "reading" in entry and entry["reading"] != reading:
            raise ValueError(f"{out}: run {name} was read with {entry['reading']}, not {reading}; "
                             "give another --out or the same arguments")
    for run_dir in learner_runs(results, spec, "palm"):
        name = os.path.basename(run_dir)
        if name not in found:
            found[name] = {**measure(run_dir), **({"reading": reading} if reading is not None else {})}
            write_json_atomic(out, found, indent=1)
            logging.info("%s done", name)
    return found


def over_runs(runs: list[dict[str, Any]], score: Callable[[dict[str, Any]], float]) -> tuple[float, float, float]:
    """(mean, low, high) of ``score`` over runs: the t interval of ``experiments.intervals``."""
    from experiments.intervals import mean_interval

    estimate = mean_interval([score(run) for run in runs])
    return estimate.estimate, estimate.low, estimate.high


def paired_over_runs(runs: list[dict[str, Any]], score_a: Callable[[dict[str, Any]], float],
                     score_b: Callable[[dict[str, Any]], float]) -> tuple[float, float, float]:
    """(mean, low, high) of score_a - score_b over runs, both read from each run: the paired t interval."""
    from experiments.intervals import difference

    test = difference([score_a(run) for run in runs], [score_b(run) for run in runs], paired=True)
    return test.estimate, test.low, test.high


PROTOCOL_EPISODES = 2  #: the protocol's evaluation episodes per person


def protocol_job_people(results: str, spec: str, row: str, draw: int) -> list[tuple[str, Any, list, dict]]:
    """(split, population, members, references) of the splits job ``draw`` of ``row`` was evaluated on:
    IND and OOD with its own draw's train and test people, OOD-person with its new people's train people."""
    from experiments.pipeline import EVALUATION, reference_returns, run_path

    with open(os.path.join(run_path(results, f"{spec}@{draw}", row, draw), EVALUATION), encoding="utf-8") as handle:
        person_draw = json.load(handle)["person_draw"]
    splits = []
    for split, draw_name, members in (("IND", f"{spec}@{draw}", "train"), ("OOD", f"{spec}@{draw}", "test"),
                                      ("OOD-person", person_draw, "train")):
        people = protocol_draw(results, spec, draw_name)
        splits.append((split, people, people.members(members), reference_returns(results, draw_name, members)))
    return splits


def protocol_job_scores(splits: list[tuple[str, Any, list, dict]], draw: int, policy: Any) -> dict[str, float]:
    """``policy`` evaluated as job ``draw`` was on its ``splits`` (:func:`protocol_job_people`; the
    protocol's episodes, the job's seed): normalized mean return against the folder's references."""
    from learners.evaluation import member_evaluation, normalized_mean_return

    out = {}
    for split, people, members, references in splits:
        returns = member_evaluation(people, members, policy, PROTOCOL_EPISODES, seed=draw).returns
        out[split] = float(normalized_mean_return(returns, references["zero"], references["expert"]))
    return out
