"""A griffe extension for the documentation site: Sphinx roles in docstrings as inline code.

The docstrings cross-reference in reST (``:class:`~learners.api.Learner```), which Markdown would
show as it is. This turns each role into inline code of the name it points at (the last part only
where the name starts with ``~``, as Sphinx does), so the API pages read as the code's help() does.
mkdocs.yml loads it (``extensions`` of the python handler).
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|attr|mod|data|exc|obj|const):`(~?)([^`]+)`")


def plain_roles(text: str) -> str:
    """``:class:`~a.b.C``` -> ```C```, ``:func:`a.f``` -> ```a.f```."""
    return _ROLE.sub(lambda m: f"`{m.group(2).rsplit('.', 1)[-1] if m.group(1) else m.group(2)}`", text)


class SphinxRolesAsCode(griffe.Extension):
    """Rewrites every object's docstring once it is loaded."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = plain_roles(obj.docstring.value)
