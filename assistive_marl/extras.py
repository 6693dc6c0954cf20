"""Which optional extra of the package brings a module, for the error a user sees without it.

The env library needs numpy, pybullet, gymnasium and pettingzoo only; the layers above it
(learners, populations, experiments) need the ``train`` extra, Ray the ``distributed`` one. A module
of those layers that imports an optional dependency at its top turns the bare
``ModuleNotFoundError: No module named 'torch'`` into one that says what to install.
"""

from __future__ import annotations

__all__ = ["EXTRAS", "missing_extra"]

#: optional top-level modules -> the extra (pyproject.toml) that installs them
EXTRAS = {"torch": "train", "torchrl": "train", "tensordict": "train", "safetensors": "train", "matplotlib": "train",
          "tensorboard": "train", "ray": "distributed"}


def missing_extra(error: ModuleNotFoundError, needed_by: str) -> ModuleNotFoundError:
    """``error`` again, with the extra to install when its module is an optional dependency."""
    top = (error.name or "").partition(".")[0]
    if top not in EXTRAS:
        return error
    extra = EXTRAS[top]
    return ModuleNotFoundError(f"{needed_by} needs {top!r}, which comes with the {extra!r} extra: "
                               f"pip install 'assistive-marl[{extra}]'", name=error.name)
