"""How a run is seeded: every random draw derives from (a seed, a purpose, a key), nothing else.

A job has one integer seed (a learner's ``config.seed``, a co-optimization run's seed). Each random
stream it uses is named by a *purpose* and a *key* of integers, and drawn from
``numpy.random.SeedSequence(seed, spawn_key=(code(purpose), *key))``, so that a stream never depends
on what else the process drew before it, on how many scenes play at once, or on which process plays
them. A rollout's scenes are keyed by their index in the whole rollout (scene ``j`` of an evaluation
is the ``j``-th of the split's member-major list of episodes, whatever chunk it plays in), so
playing N scenes in one chunk, in chunks of any size, or across processes draws the same numbers.

The purposes, and what their keys are:

=====================  ==========================  ===============================================
purpose                key                         draws
=====================  ==========================  ===============================================
``train-rollout``      (iteration,)                the rollout seed of a training iteration
``evaluation``         (interaction,)              the rollout seed of an evaluation (``seed`` the
                                                   learner's; ``interaction`` k of K episodes)
``adaptation-data``    () / (episode,)             the rollout seed of an adaptation's episodes (per-episode
                                                   schedule: episode e's, under that seed)
``adaptation-check``   ()                          ... of the episodes that check an adaptation
``adaptation-steps``   () / (step,)                an adaptation's steps seed; under it, torch's seed for
                                                   step k's latent samples
``selection-train``    (train member index,)       the rollout seed of a mini train set (choosing
``selection-eval``     (train member index,)       the adaptation's settings on train humans)
``selection-steps``    (train member index,)       torch's seed for those adaptations
``adapter-rollout``    (iteration,)                RMA phase 2's rollout seed
``adapter-batches``    ()                          RMA phase 2's mini-batch order
``pair-evaluation``    ()                          a co-optimization run's report rollouts
``scene``              (scene key, episode)        a scene's member draw, then its reset seed
``policy-noise``       (scene key, episode)        a sampling policy's noise for one episode
``latent-offset``      (scene key, episode)        PALM's training latent offset for one episode
``human-bias``         (scene key, episode)        the constant in a training human's action for one
                                                   episode (the trainer's ``human_action_bias``)
``online-bias``        ()                          the rollout seed of the train-human episodes PALM's
                                                   online offset measures its bias on
``gate-data``          ()                          which partner people the gate's classifier data plays
``gate-rollout``       (driver,)                   the rollout seed of that data, per driving GRU
``gate-batches``       (0,) / (1,)                 torch's seed for the classifier's initial weights /
                                                   its mini-batches
``transfer-scores``    (0,)                        the rollout seed of the transfer gate's scores of each
                                                   training draw's teacher with each draw's people
``gate-calibration``   (0,)                        the rollout seed of the episodes a gate's threshold is
                                                   picked on
=====================  ==========================  ===============================================

A rollout seed is itself ``derive_seed(job seed, purpose, *key)``; the scenes of that rollout draw
from ``generator(rollout seed, "scene", scene key, episode)``, where ``episode`` counts the scene's
resets since the rollout's seeded reset. Seeds handed to APIs that take an int (``env.reset(seed)``,
``torch.manual_seed``) are 31-bit, so every library takes them.
"""

from __future__ import annotations

import zlib

import numpy as np

__all__ = ["PURPOSES", "check_seed", "derive_seed", "generator", "seed_sequence"]

PURPOSES = (
    "train-rollout", "evaluation", "adaptation-data", "adaptation-check", "adaptation-steps", "selection-train",
    "selection-eval", "selection-steps", "adapter-rollout", "adapter-batches", "pair-evaluation", "scene",
    "policy-noise", "latent-offset", "online-bias", "gate-data", "gate-rollout", "gate-batches", "transfer-scores",
    "gate-calibration", "human-bias", "training-stream",
)

#: a purpose's code in the spawn key: a hash of its name, so that adding a purpose moves no other stream
_CODES = {name: zlib.crc32(name.encode()) for name in PURPOSES}


def check_seed(seed: object) -> int:
    """``seed`` as an int, or a ValueError that says an int >= 0 was expected."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: expected an int >= 0, got {seed!r}")
    return int(seed)


def seed_sequence(seed: int, purpose: str, *key: int) -> np.random.SeedSequence:
    """The stream of ``purpose`` under ``seed`` for ``key`` (integers >= 0)."""
    if purpose not in _CODES:
        raise ValueError(f"purpose: expected one of {list(PURPOSES)}, got {purpose!r}")
    seed = check_seed(seed)
    parts = tuple(int(k) for k in key)
    if any(k < 0 for k in parts):
        raise ValueError(f"key: expected integers >= 0, got {key!r}")
    return np.random.SeedSequence(seed, spawn_key=(_CODES[purpose], *parts))


def generator(seed: int, purpose: str, *key: int) -> np.random.Generator:
    """A numpy Generator on the stream of ``purpose`` under ``seed`` for ``key``."""
    return np.random.Generator(np.random.PCG64(seed_sequence(seed, purpose, *key)))


def derive_seed(seed: int, purpose: str, *key: int) -> int:
    """A 31-bit int seed from the stream of ``purpose`` under ``seed`` for ``key``."""
    return int(seed_sequence(seed, purpose, *key).generate_state(1)[0] >> 1)
