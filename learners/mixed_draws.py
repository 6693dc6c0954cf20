"""Populations mixed across draws of one spec (docs/new-people.md): another draw's experts with a
draw's people (:class:`BorrowedExperts`), and the humans of several draws as one population of
training partners (:class:`PopulationUnion`).

The OOD-person split meets a robot trained on population draw i with the humans of draw j. Before a
learner is judged there, the split itself is judged: draw i's own experts, which observe the task,
play with draw j's humans (:class:`BorrowedExperts`, matched member by member on their condition,
the same task and action penalty). Normalized by draw j's zero robot and own experts, that score is
what perfect task inference buys on the split with draw i's conventions: if it is far below 1, the
new people need a robot that adapts to how they move, not only to what they want.

A robot trained with the humans of several draws (issue 40's candidate 4, more diverse partners, in
the form of whole co-optimization runs rather than Fictitious Co-Play's earlier checkpoints) trains on
their :class:`PopulationUnion`: every member of every draw, each with its own human and expert.
"""

from __future__ import annotations

import json
from typing import Any, Callable, Sequence

import numpy as np

from learners.api import HumanPopulation
from learners.evaluation import member_returns, normalized_mean_return

__all__ = ["BorrowedExperts", "PopulationUnion", "borrowed_expert_scores", "condition_key", "union_draws"]


def condition_key(condition: dict[str, Any]) -> str:
    """A condition as one string (equal conditions, equal strings): the same condition in two draws of a spec."""
    return json.dumps(condition, sort_keys=True)


class BorrowedExperts:
    """A population whose humans are ``people``'s and whose experts are ``experts``'s: member m's expert
    is the robot of ``experts``'s member with m's condition (both draws of one spec have the same conditions)."""

    def __init__(self, people: HumanPopulation, experts: HumanPopulation) -> None:
        _check_one_spec("borrowed experts", people, experts)
        self.people, self.experts = people, experts
        self.env_id, self.spec = people.env_id, people.spec
        by_condition: dict[str, Any] = {}
        for member in experts.members():
            key = condition_key(member.condition)
            if key in by_condition:  # two runs of one draw at the same condition (a spec with several seeds): no one match
                raise ValueError(f"borrowed experts: members {by_condition[key].id!r} and {member.id!r} of the experts' population "
                                 "share a condition; expected one member per condition (a draw of one co-optimization seed)")
            by_condition[key] = member
        missing = [m.id for m in people.members() if condition_key(m.condition) not in by_condition]
        if missing:
            raise ValueError(f"borrowed experts: {len(missing)} of the people's members (first {missing[0]!r}) have a condition that no "
                             "member of the experts' population has; expected two draws of one spec")
        self._match = {m.id: by_condition[condition_key(m.condition)] for m in people.members()}

    def members(self, split: str | None = None) -> list[Any]:
        return self.people.members(split)

    def human(self, member: Any) -> Callable[[np.ndarray], np.ndarray]:
        return self.people.human(member)

    def expert(self, member: Any) -> Callable[[np.ndarray], np.ndarray]:
        return self.experts.expert(self.match(member))

    def match(self, member: Any) -> Any:
        """The member of the experts' population with ``member``'s condition."""
        return self._match[member.id]


def borrowed_expert_scores(people: HumanPopulation, experts: HumanPopulation, splits: Sequence[str] = ("train", "test"),
                           episodes: int = 2, seed: int = 0) -> dict[str, float]:
    """Per split of ``people``: the normalized mean return of ``experts``'s experts with ``people``'s
    humans, normalized by ``people``'s zero robot and own experts (1: as good as their own)."""
    borrowed = BorrowedExperts(people, experts)
    out = {}
    for split in splits:
        members = people.members(split)
        zero = member_returns(people, members, "zero", episodes, seed)
        own = member_returns(people, members, "expert", episodes, seed)
        out[split] = normalized_mean_return(member_returns(borrowed, members, "expert", episodes, seed), zero, own)
    return out


class PopulationUnion:
    """The members of several populations of one env as one population, each member with its own
    population's human and expert (member ids must differ: draws of one spec name their runs by seed)."""

    def __init__(self, populations: Sequence[HumanPopulation]) -> None:
        if not populations:
            raise ValueError("population union: expected at least one population, got none")
        first = populations[0]
        for other in populations[1:]:
            _check_one_spec("population union", first, other)
        self.populations = tuple(populations)
        self.env_id, self.spec = first.env_id, first.spec
        self._owner: dict[str, HumanPopulation] = {}
        for population in self.populations:
            for member in population.members():
                if member.id in self._owner:
                    raise ValueError(f"population union: member id {member.id!r} is in two of the populations; expected distinct "
                                     "members (draws of one spec with different co-optimization seeds)")
                self._owner[member.id] = population

    def members(self, split: str | None = None) -> list[Any]:
        return [member for population in self.populations for member in population.members(split)]

    def human(self, member: Any) -> Callable[[np.ndarray], np.ndarray]:
        return self._owner[member.id].human(member)

    def expert(self, member: Any) -> Callable[[np.ndarray], np.ndarray]:
        return self._owner[member.id].expert(member)

    def is_partner(self, member: Any) -> bool:
        """Whether ``member`` is a partner draw's (any population but the first, the learner's own)."""
        return self._owner[member.id] is not self.populations[0]

    def draw_index(self, member: Any) -> int:
        """The index in :attr:`populations` of ``member``'s population (0: the learner's own)."""
        return next(i for i, population in enumerate(self.populations) if population is self._owner[member.id])


def union_draws(learner: str, population: Any) -> tuple[HumanPopulation, ...]:
    """The draws of ``population`` for a learner that needs partner draws, or a clear error that names ``learner``."""
    populations = getattr(population, "populations", None)
    if populations is None or getattr(population, "is_partner", None) is None or len(populations) < 2:
        raise ValueError(f"learner {learner!r}: expected the humans of several population draws (a PopulationUnion: the own "
                         f"draw first, then partner draws; a preset's partner_draws row), got {type(population).__name__}")
    return tuple(populations)


def _env_kwargs(population: HumanPopulation) -> dict[str, Any]:
    return dict(getattr(population.spec, "env_kwargs", None) or {})


def _check_one_spec(what: str, first: HumanPopulation, other: HumanPopulation) -> None:
    """A ValueError unless the two populations play one env with the same env_kwargs (draws of one spec)."""
    if other.env_id != first.env_id or _env_kwargs(other) != _env_kwargs(first):
        raise ValueError(f"{what}: {first.env_id!r} with env_kwargs {_env_kwargs(first)} against {other.env_id!r} with "
                         f"{_env_kwargs(other)}; expected draws of one spec (the same env and env_kwargs)")
