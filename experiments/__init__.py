"""The experiment layer, on top of everything: presets per setting, the pipeline (``reproduce``),
tables, charts and the command-line glue of learners with population archives (``train``, ``eval``).

Import direction: ``assistive_marl`` <- ``learners`` <- ``populations`` <- ``experiments``.
"""
