"""The layering of the packages: imports run down assistive_marl < learners < populations < experiments,
with no cycle (tools/check_layers.py), and the checker itself catches both faults."""

from project_tools import ROOT, load_tool


def _checker():
    return load_tool("check_layers")


def test_the_tree_has_no_upward_import_and_no_cycle():
    upward, cycles = _checker().check(ROOT)
    assert upward == [] and cycles == []


def test_the_checker_finds_an_upward_lazy_import_and_a_cycle(tmp_path):
    (tmp_path / "assistive_marl").mkdir()
    (tmp_path / "learners").mkdir()
    (tmp_path / "assistive_marl" / "__init__.py").write_text("")
    (tmp_path / "assistive_marl" / "cli.py").write_text("def main():\n    from learners.train import go\n")
    (tmp_path / "learners" / "__init__.py").write_text("")
    (tmp_path / "learners" / "a.py").write_text("from . import b\n")
    (tmp_path / "learners" / "b.py").write_text("import learners.a\n")
    upward, cycles = _checker().check(str(tmp_path))
    assert len(upward) == 1 and "assistive_marl" in upward[0] and "learners.train" in upward[0]
    assert cycles == [["learners.a", "learners.b", "learners.a"]]


def test_the_rl_plumbing_is_a_layer_below_the_rest_of_learners(tmp_path):
    """learners.rl may import assistive_marl and itself; an import of another learners module is upward."""
    (tmp_path / "learners" / "rl").mkdir(parents=True)
    (tmp_path / "learners" / "__init__.py").write_text("")
    (tmp_path / "learners" / "api.py").write_text("from learners.rl import ppo\n")
    (tmp_path / "learners" / "rl" / "__init__.py").write_text("")
    (tmp_path / "learners" / "rl" / "ppo.py").write_text("from learners.rl.knobs import knob\nimport learners.api\n")
    (tmp_path / "learners" / "rl" / "knobs.py").write_text("")
    upward, cycles = _checker().check(str(tmp_path))
    assert upward == [f"{tmp_path / 'learners' / 'rl' / 'ppo.py'}: imports learners.api"]
    assert cycles == [["learners.api", "learners.rl.ppo", "learners.api"]]

