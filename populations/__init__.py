"""Synthetic human populations: specs, co-optimization runs, archives and sampling (see docs/populations.md).

Import direction: ``assistive_marl`` <- ``learners`` <- ``populations`` <- ``experiments``.
"""


def load(reference: str):
    """A population archive from its directory or ``zoo:NAME`` (``populations.archive.Population.load``)."""
    from populations.archive import Population

    return Population.load(reference)
