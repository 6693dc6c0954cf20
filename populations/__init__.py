"""Synthetic human populations: specs, co-optimization, archives and sampling.

Not built yet (issue 3): this package holds the seam. Import direction:
``assistive_marl`` <- ``learners`` <- ``populations``.
"""
