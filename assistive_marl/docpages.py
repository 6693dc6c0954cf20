"""Doc pages generated from the env modules' docstrings (the docstring is the page)."""

from __future__ import annotations

import inspect
import os

from assistive_marl.files import write_atomic
from assistive_marl.registration import list_envs, spec

__all__ = ["env_page", "write_env_pages"]


def env_page(env_id: str) -> str:
    cls = spec(env_id).load()
    doc = inspect.getmodule(cls).__doc__ or ""
    title, _, body = doc.strip().partition("\n")
    return f"# {title.strip()}\n{body.rstrip()}\n\n<!-- generated from {cls.__module__}; edit the docstring, then run `assistive-marl docs` -->\n"


def write_env_pages(directory: str) -> list[str]:
    """Write ``<id>.md`` for every env; returns the paths."""
    os.makedirs(directory, exist_ok=True)
    paths = []
    for env_id in list_envs():
        path = os.path.join(directory, f"{env_id}.md")
        write_atomic(path, env_page(env_id))
        paths.append(path)
    return paths
