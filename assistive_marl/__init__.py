"""assistive-marl: assistive human-robot tasks on PyBullet as PettingZoo multi-agent environments.

>>> import assistive_marl
>>> env = assistive_marl.make("ItchScratching-v0")
>>> observations, infos = env.reset(seed=0)

The library needs numpy, pybullet, gymnasium and pettingzoo only; torch is for ``learners`` and
``populations``.
"""

from assistive_marl.core import AGENTS, HUMAN, ROBOT, AssistiveEnv
from assistive_marl.registration import EnvSpec, list_envs, make, register, spec

__version__ = "0.1.0"

__all__ = ["make", "list_envs", "register", "spec", "EnvSpec", "AssistiveEnv", "AGENTS", "HUMAN", "ROBOT", "__version__"]
