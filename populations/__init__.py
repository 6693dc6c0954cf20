"""Synthetic human populations: specs, co-optimization runs, archives and sampling (see docs/populations.md).

Import direction: ``assistive_marl`` <- ``learners`` <- ``populations`` <- ``experiments``.
"""
