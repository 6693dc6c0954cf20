"""Doc pages generated from the env modules' docstrings (the docstring is the page)."""

from __future__ import annotations

import inspect
import os

from assistive_marl.files import write_atomic
from assistive_marl.registration import list_envs, spec

__all__ = ["env_page", "write_env_pages"]


def env_page(env_id: str, image: str | None = None) -> str:
    """The page of ``env_id``: its module docstring (first line the title), with ``image`` (a path
    relative to the page, e.g. a GIF of ``assistive-marl render``) shown under the title."""
    cls = spec(env_id).load()
    doc = inspect.getmodule(cls).__doc__ or ""
    title, _, body = doc.strip().partition("\n")
    picture = f"\n![{env_id}]({image})\n" if image else ""
    return (f"# {title.strip()}\n{picture}{body.rstrip()}\n\n"
            f"<!-- generated from {cls.__module__}; edit the docstring, then run `assistive-marl docs` -->\n")


def write_env_pages(directory: str, images: str | None = None) -> list[str]:
    """Write ``<id>.md`` for every env, each showing ``<images>/<id>.gif`` where that file exists;
    returns the paths."""
    os.makedirs(directory, exist_ok=True)
    paths = []
    for env_id in list_envs():
        path = os.path.join(directory, f"{env_id}.md")
        gif = os.path.join(images, f"{env_id}.gif") if images else None
        image = os.path.relpath(gif, directory).replace(os.sep, "/") if gif and os.path.exists(gif) else None
        write_atomic(path, env_page(env_id, image))
        paths.append(path)
    return paths
