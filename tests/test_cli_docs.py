"""The command line, the generated doc pages, and the torch-free import of the env library."""

import json
import os
import subprocess
import sys

from PIL import Image

import assistive_marl
from assistive_marl.cli import main
from assistive_marl.docpages import env_page
from project_tools import ROOT, load_tool


def test_envs_json(capsys):
    assert main(["envs", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["id"] for r in rows] == assistive_marl.list_envs()
    itch = next(r for r in rows if r["id"] == "ItchScratching-v0")
    assert itch["agents"]["robot_0"] == {"observation": [25], "action": [7]}


def test_render_writes_gif(tmp_path, capsys):
    out = tmp_path / "reach.gif"
    assert main(["render", "AssistiveReacher-v0", "--out", str(out), "--steps", "6", "--width", "64", "--height", "48"]) == 0
    assert f"wrote 7 frames to {out}" in capsys.readouterr().out  # the reset's frame, then one per step: 1 + 6
    with Image.open(out) as gif:  # the demo arm moves every step, so no two frames merge
        assert gif.size == (64, 48) and gif.n_frames == 7
        assert gif.info["duration"] == 100  # 10 frames a second, the env's 0.1 s step
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".partial")]


def test_unknown_env_is_a_clear_error(tmp_path, capsys):
    assert main(["render", "Nope-v0", "--out", str(tmp_path / "x.gif")]) == 2
    assert "unknown env id 'Nope-v0'" in capsys.readouterr().err


def test_bench_small(capsys):
    assert main(["bench", "--env", "AssistiveReacher-v0", "--steps", "1000", "--resets", "50", "--json"]) == 0
    (result,) = json.loads(capsys.readouterr().out)
    assert result["steps_per_s"] > 100
    assert 0.0 < result["physics_share"] < 1.0
    assert 0.0 < result["reset_median_ms"] <= result["reset_p99_ms"]


def test_bench_packing_compares_the_two_layouts(capsys):
    assert main(["bench", "--packing", "--env", "AssistiveReacher-v1", "--steps", "160", "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["mb_alone"] > 20 and row["mb_packed"] < row["mb_alone"] / 4  # a client is ~28 MB, a reacher's bodies ~0.1
    assert row["sps_alone"] > 100 and row["sps_packed"] > 100


def test_doc_pages_match_docstrings():
    for env_id in assistive_marl.list_envs():
        with open(os.path.join(ROOT, "docs", "envs", f"{env_id}.md"), encoding="utf-8") as handle:
            page = handle.read()
        assert page == env_page(env_id, f"../img/{env_id}.gif"), f"docs/envs/{env_id}.md is stale: run `assistive-marl docs`"
        assert os.path.exists(os.path.join(ROOT, "docs", "img", f"{env_id}.gif"))  # the GIF the page shows


def test_env_library_imports_without_torch():
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('torch', 'torchrl', 'tensordict'):\n"
        "            raise ImportError('blocked ' + name)\n"
        "sys.meta_path.insert(0, Block())\n"
        "import assistive_marl\n"
        "env = assistive_marl.make('ItchScratching-v0'); env.reset(seed=0)\n"
        "assert not any(m.split('.')[0] in ('torch', 'torchrl', 'tensordict') for m in sys.modules)\n"
        "import importlib, pkgutil\n"
        "for info in pkgutil.walk_packages(assistive_marl.__path__, 'assistive_marl.'):\n"
        "    importlib.import_module(info.name)  # every module of the env library, not only the package\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)


def test_site_shows_sphinx_roles_as_code():
    roles = load_tool("docs_griffe")
    text = "See :class:`~learners.api.Learner`, :func:`learners.api.make_config` and :py:meth:`~a.B.c` (``x``)."
    assert roles.plain_roles(text) == "See `Learner`, `learners.api.make_config` and `c` (``x``)."


def test_site_turns_doctests_and_literal_blocks_into_code():
    griffe_ext = load_tool("docs_griffe")
    text = "Intro.\n\n>>> import a\n>>> a.f()\n3\n\nLayout::\n\n    x/  the root\n      y  a file\n\nAfter."
    assert griffe_ext.code_blocks(text) == (
        "Intro.\n\n```python\n>>> import a\n>>> a.f()\n3\n```\n\nLayout:\n\n```\nx/  the root\n  y  a file\n```\n\nAfter.")
    assert griffe_ext.code_blocks("No code: a::b here.") == "No code: a::b here."


def test_site_documents_fields_from_their_comments():
    griffe_ext = load_tool("docs_griffe")
    lines = ["class C:", "    a: int = 1  #: the a", "    #: the b,", "    #: on two lines", "    b: int = 2",
             "    c: int = 3  # not a doc", '    d: str = "#: a string, not a doc"', '    e: str = "#:"  #: the e', "    f = g(1,  #: the f"]
    assert [griffe_ext.comment_doc(lines, n) for n in (2, 5, 6, 7, 8, 9)] == [
        "the a", "the b, on two lines", None, None, "the e", "the f"]


def test_home_page_opens_with_the_readme():
    home = load_tool("home_page")
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as handle:
        door = home.front_door(handle.read())
    with open(os.path.join(ROOT, "docs", "index.md"), encoding="utf-8") as handle:
        page = handle.read()
    assert page.startswith(door + home.OWN_PART), "docs/index.md's front door differs from the README's: run tools/home_page.py"
    assert "](docs/" not in door and "img/ItchScratching-v0.gif" in door


def test_every_doc_page_is_in_the_site():
    """mkdocs.yml's nav lists every page under docs/ (the strict build warns of the others; this says which)."""
    with open(os.path.join(ROOT, "mkdocs.yml"), encoding="utf-8") as handle:
        nav = handle.read().split("\nnav:", 1)[1]
    pages = {os.path.relpath(os.path.join(root, name), os.path.join(ROOT, "docs"))
             for root, _, names in os.walk(os.path.join(ROOT, "docs")) for name in names if name.endswith(".md")}
    assert sorted(p for p in pages if f": {p}" not in nav) == []
