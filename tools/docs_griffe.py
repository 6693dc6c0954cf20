"""A griffe extension for the documentation site: docstrings as the code's help() reads them.

mkdocs.yml loads it (``extensions`` of the python handler). Once an object is loaded it

- gives an attribute without a docstring the ``#:`` comment that documents it (Sphinx's convention:
  on the line itself, or the ``#:`` lines just above), so config fields show with their one-line
  docs; their ranges show in their values (``knob(300, low=1)``);
- turns reST into what Markdown renders: a role (``:class:`~learners.api.Learner```) into inline code
  of the name it points at (the last part only where the name starts with ``~``, as Sphinx does), a
  run of ``>>>`` lines into a Python code block, and a literal block (a paragraph ending in ``::``
  and the indented lines after it) into a code block.
"""

from __future__ import annotations

import io
import re
import textwrap
import tokenize
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|attr|mod|data|exc|obj|const):`(~?)([^`]+)`")


def plain_roles(text: str) -> str:
    """``:class:`~a.b.C``` -> ```C```, ``:func:`a.f``` -> ```a.f```."""
    return _ROLE.sub(lambda m: f"`{m.group(2).rsplit('.', 1)[-1] if m.group(1) else m.group(2)}`", text)


def code_blocks(text: str) -> str:
    """Doctest runs (``>>>`` / ``...`` lines and the output after them, up to a blank line) and reST
    literal blocks (``Text::``, a blank line, indented lines) as fenced code blocks."""
    lines, out, i = text.split("\n"), [], 0
    while i < len(lines):
        line = lines[i]
        if line.lstrip().startswith(">>>"):
            block = []
            while i < len(lines) and lines[i].strip():
                block.append(lines[i])
                i += 1
            out += ["```python", *textwrap.dedent("\n".join(block)).split("\n"), "```"]
            continue
        if line.rstrip().endswith("::") and i + 1 < len(lines) and not lines[i + 1].strip():
            base = len(line) - len(line.lstrip())
            j = i + 2
            block = []
            while j < len(lines) and (not lines[j].strip() or len(lines[j]) - len(lines[j].lstrip()) > base):
                block.append(lines[j])
                j += 1
            while block and not block[-1].strip():
                block.pop()
            if block:
                head = line.rstrip()[:-2].rstrip()
                # "Text::" reads "Text:"; a lone "::" disappears (reST's own rules)
                out += ([head + ":"] if head else []) + ["", "```", *textwrap.dedent("\n".join(block)).split("\n"), "```", ""]
                i = j
                continue
        out.append(line)
        i += 1
    return "\n".join(out)


def comment_doc(lines: list[str], lineno: int) -> str | None:
    """The ``#:`` documentation of the statement starting on line ``lineno`` (1-based) of ``lines``:
    its trailing ``#:`` comment, else the ``#:`` lines just above it; None when it has neither."""
    line = lines[lineno - 1]
    comment = _comment(line)
    if comment and comment.startswith("#:") and not line.lstrip().startswith("#") and comment[2:].strip():
        return comment[2:].strip()
    above = []
    row = lineno - 2
    while row >= 0 and lines[row].strip().startswith("#:"):
        above.insert(0, lines[row].strip()[2:].strip())
        row -= 1
    return " ".join(above) or None


def _comment(line: str) -> str | None:
    """The comment token of one source line (a ``#:`` inside a string is not one); None without one.
    A line whose statement goes on past it still yields its tokens up to the line's end."""
    comment = None
    try:
        for token in tokenize.generate_tokens(io.StringIO(line).readline):
            if token.type == tokenize.COMMENT:
                comment = token.string
    except (tokenize.TokenError, SyntaxError):  # an unclosed bracket or string: the line is part of a longer statement
        pass
    return comment


class SphinxRolesAsCode(griffe.Extension):
    """Gives attributes their ``#:`` docs and rewrites every docstring once it is loaded."""

    def on_instance(self, *, obj: griffe.Object, agent: Any = None, **kwargs: Any) -> None:
        if obj.is_attribute and obj.docstring is None and obj.lineno and obj.filepath:
            try:
                source = obj.lines_collection[obj.filepath]
            except KeyError:
                source = None
            doc = comment_doc(source, obj.lineno) if source else None
            if doc:
                obj.docstring = griffe.Docstring(doc, lineno=obj.lineno, parent=obj,
                                                 parser=getattr(agent, "docstring_parser", None),
                                                 parser_options=getattr(agent, "docstring_options", None))
        if obj.docstring is not None:
            obj.docstring.value = code_blocks(plain_roles(obj.docstring.value))
