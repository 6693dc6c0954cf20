"""The site's home page opens with the README's front door: this writes that part of docs/index.md.

The README is the source (what the project is, GIFs, install, a first env, the two commands, the
verdict, platforms); docs/index.md carries the same sections with links and images made relative to
docs/, then its own (the envs' conventions). Run ``python tools/home_page.py`` after editing the
README; tests/test_cli_docs.py fails while the two differ.
"""

from __future__ import annotations

import os
import re

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SECTIONS = ("Install", "A first env", "Two commands", "Does PALM do what the paper says?", "Supported platforms")
#: where docs/index.md's own part starts
OWN_PART = "## The envs and their conventions\n"


def front_door(readme: str) -> str:
    """The README's title, opening and ``SECTIONS``, with ``docs/`` dropped from links and images."""
    head, _, rest = readme.partition("\n## ")
    parts = {chunk.split("\n", 1)[0]: "## " + chunk.rstrip() + "\n" for chunk in rest.split("\n## ")}
    missing = [s for s in SECTIONS if s not in parts]
    if missing:
        raise ValueError(f"README.md lacks the sections {missing}; expected {list(SECTIONS)}")
    text = head.rstrip() + "\n\n" + "\n".join(parts[s] for s in SECTIONS) + "\n"
    return re.sub(r"(\]\(|\[)docs/", r"\1", text)


def main() -> None:
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as handle:
        readme = handle.read()
    path = os.path.join(ROOT, "docs", "index.md")
    with open(path, encoding="utf-8") as handle:
        page = handle.read()
    if OWN_PART not in page:
        raise ValueError(f"{path} lacks its own part's heading {OWN_PART.strip()!r}")
    own = OWN_PART + page.split(OWN_PART, 1)[1]
    page = front_door(readme) + own  # made whole before the file is opened for writing
    with open(path, "w", encoding="utf-8") as handle:
        handle.write(page)


if __name__ == "__main__":
    main()
