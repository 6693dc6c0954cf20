"""A draw standing beside itself in a union: its members under other ids, its humans as they are or
replaced, for tests of the learners that train with partner draws."""

from types import SimpleNamespace

import numpy as np


class RenamedDraw:
    """``population``'s members under other ids (``prefix/``); ``human``, if given, replaces each
    member's human: ``human(original)`` -> the stand-in (a draw of other people at the same tasks)."""

    def __init__(self, population, prefix, human=None):
        self._population, self.env_id, self.spec = population, population.env_id, population.spec
        self._members = {f"{prefix}/{m.id}": m for m in population.members()}
        self._renamed = [SimpleNamespace(**{**vars(m), "id": key}) for key, m in self._members.items()]
        self._human = human

    def members(self, split=None):
        return [m for m in self._renamed if split is None or m.split == split]

    def human(self, member):
        original = self._population.human(self._members[member.id])
        return original if self._human is None else self._human(original)

    def expert(self, member):
        return self._population.expert(self._members[member.id])


def other_people(original):
    """Other people at the same tasks (a ``RenamedDraw`` ``human``): a human that pushes one way whatever it sees."""
    return lambda obs: np.full_like(np.asarray(original(obs), dtype=np.float64), 0.8)


def log_rows(path):
    """A training log's rows (``log.csv``, ``adapter_log.csv``) without their timings: what a seeded run repeats."""
    lines = path.read_text().splitlines()
    keep = [i for i, name in enumerate(lines[0].split(",")) if name != "seconds"]
    return [[row.split(",")[i] for i in keep] for row in lines[1:]]
