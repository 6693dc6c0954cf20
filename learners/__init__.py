"""Robot learners (PALM, baselines, PPO on TorchRL), trained against frozen population humans.

Not built yet (issue 4): this package holds the seam. It imports torch, never the reverse:
``assistive_marl`` <- ``learners`` <- ``populations``.
"""
