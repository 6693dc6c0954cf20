"""Every knob's valid range is declared with it and refused by name, before any work starts."""

import dataclasses
import re
import subprocess
import sys

import pytest

from learners.api import get_learner, list_learners, make_config
from learners.rl.knobs import Range


def test_ranges_describe_and_accept_by_hand():
    assert Range(low=1, integer=True).describe() == "an int >= 1"
    assert Range(low=0, low_open=True).describe() == "a number > 0"
    assert Range(low=0, high=1).describe() == "a number >= 0 and <= 1"
    assert Range(choices=("a", "b")).describe() == "one of ('a', 'b')"
    assert Range(low=0, each=True).describe() == "a sequence of numbers >= 0"
    positive = Range(low=0, low_open=True)
    assert positive.accepts(1e-9) and positive.accepts(3) and not positive.accepts(0.0)
    assert not positive.accepts(float("nan")) and not positive.accepts(float("inf")) and not positive.accepts(True)
    assert not Range(low=1, integer=True).accepts(2.0) and Range(low=1, integer=True).accepts(2)
    assert Range(low=0, high=1).accepts(1.0) and not Range(low=0, high=1, high_open=True).accepts(1.0)
    assert Range(low=0, each=True).accepts((0.0, 1.0)) and not Range(low=0, each=True).accepts((1.0, -1.0))


@pytest.mark.parametrize("name", [n for n in list_learners()])
def test_every_learner_default_is_valid_and_every_bound_is_enforced(name):
    config = make_config(name)
    for field in dataclasses.fields(config):
        valid = field.metadata.get("range")
        if valid is None:
            continue
        if valid.choices is not None:
            bad = "not-a-choice"
        elif valid.each:
            bad = (-1.0,) if valid.low is not None else None
        elif valid.low is not None:
            bad = valid.low if valid.low_open else valid.low - 1
        elif valid.high is not None:
            bad = valid.high + 1 if not valid.high_open else valid.high
        else:  # any finite value (the gate's threshold, a logit)
            bad = float("nan")
        if bad is None:
            continue
        with pytest.raises(ValueError, match=f"^{field.name}: expected .*, got {re.escape(repr(bad))}$"):
            make_config(name, {field.name: bad})


def test_the_trainer_knobs_named_in_the_issue():
    for key, bad, expected in (("iterations", -1, "an int >= 1"), ("num_envs", 0, "an int >= 1"), ("lr", 0.0, "a number > 0"),
                               ("gamma", 1.5, "a number >= 0 and <= 1"), ("critic_loss", "huber", "one of")):
        with pytest.raises(ValueError, match=f"{key}: expected {expected}"):
            make_config("mlp", {key: bad})
    from learners.adapters import get_adapter

    assert get_adapter("algorithm2").config_class().lr_candidates[0] == 1e-4  # the paper's rate is a candidate


def test_commands_refuse_bad_counts_before_any_work(tmp_path, capsys):
    from assistive_marl.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(["reproduce", "--workers", "0", "--out", str(tmp_path / "r")])
    assert exit_.value.code == 2 and "--workers: expected a positive int, got '0'" in capsys.readouterr().err
    assert main(["train", "mlp", "--population", "zoo:reacher", "--out", str(tmp_path / "t"), "--set", "iterations=-1"]) == 2
    assert "iterations: expected an int >= 1, got -1" in capsys.readouterr().err
    assert not (tmp_path / "r").exists() and not (tmp_path / "t").exists()


def test_a_missing_extra_is_named():
    """With torch absent (blocked in sys.modules), loading a population says which extra to install."""
    code = ("import sys; sys.modules['torch'] = None\n"
            "import populations\n"
            "try:\n    populations.load('zoo:reacher')\n"
            "except ModuleNotFoundError as err:\n    print(err)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "needs 'torch', which comes with the 'train' extra: pip install 'assistive-marl[train]'" in out


def test_ppo_knobs_are_declared_once():
    """The trainer's config and the co-optimization budget take PPOConfig's fields (its ranges and docs)
    with their own defaults; a default for a knob no base declares is refused."""
    import dataclasses

    from learners.rl.knobs import knob_defaults
    from learners.rl.ppo_config import PPOConfig
    from learners.trainer import TrainerConfig
    from populations.specs import CoOptBudget

    declared = {f.name: f.metadata["range"] for f in dataclasses.fields(PPOConfig)}
    for config in (TrainerConfig, CoOptBudget):
        fields = {f.name: f for f in dataclasses.fields(config)}
        assert {name: fields[name].metadata["range"] for name in declared} == declared
    assert (TrainerConfig().epochs, TrainerConfig().max_grad_norm, PPOConfig().epochs, PPOConfig().max_grad_norm) == (10, 1.0, 4, 0.5)
    assert (CoOptBudget().epochs, CoOptBudget().entropy_coeff, CoOptBudget().max_grad_norm) == (10, 0.0, 0.5)
    with pytest.raises(ValueError, match="max_grad_norm: expected a number > 0, got 0"):
        CoOptBudget(max_grad_norm=0)
    with pytest.raises(TypeError, match="no base declares"):
        @dataclasses.dataclass
        @knob_defaults(learning_rate=1.0)
        class Wrong(PPOConfig):
            pass


def test_a_run_written_before_a_knob_retired_still_loads(tmp_path):
    """TrainerConfig.interactions (always 1 outside LILI / RILI) was retired: a stored config holding 1 reads
    as before; any other value is refused by name rather than silently dropped."""
    import json

    from learners.api import read_run_info

    run = tmp_path / "run"
    run.mkdir()
    for value, ok in ((1, True), (3, False)):
        (run / "learner.json").write_text(json.dumps({"learner": "mlp", "config": {"seed": 2, "interactions": value}}))
        if ok:
            learner, _ = read_run_info(str(run))
            assert learner.config.seed == 2 and not hasattr(learner.config, "interactions")
        else:
            with pytest.raises(ValueError, match="unknown config key 'interactions'"):
                read_run_info(str(run))
    assert make_config("lili", {}).interactions == 3 and make_config("rili", {}).interactions == 4


def test_a_copied_run_must_be_the_named_learner_with_the_same_knobs(tmp_path):
    """What a run copies from another (a gate's members, a start_from) is refused unless it is the expected learner
    with the knobs that matter equal, each differing knob named with both values."""
    from learners.api import get_learner, matching_run, write_run_info

    source = tmp_path / "source"
    write_run_info(str(source), get_learner("mlp")(make_config("mlp", {"seed": 2, "iterations": 7})))
    here = make_config("mlp", {"seed": 2, "iterations": 9})
    assert matching_run(str(source), who="x", role="y", name="mlp", config=here, knobs=["seed"]).config.iterations == 7
    with pytest.raises(ValueError, match="x: member_runs .* holds a 'mlp' run with other knobs \\(iterations=7, here 9\\); "
                                         "expected a finished 'mlp' run$"):
        matching_run(str(source), who="x", role="member_runs", name="mlp", config=here, knobs=["seed", "iterations"])
    with pytest.raises(ValueError, match="holds a 'mlp' run; expected a finished 'rnn' run with these knobs"):
        matching_run(str(source), who="x", role="y", name="rnn", config=None, knobs=(), expected=" with these knobs")
    with pytest.raises(ValueError, match="not a training run"):
        matching_run(str(tmp_path / "nothing"), who="x", role="y", name="mlp", config=here, knobs=())


def _numeric(value) -> bool:
    if isinstance(value, (tuple, list)):
        return bool(value) and all(_numeric(v) for v in value)
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def test_every_numeric_knob_declares_its_range():
    """A numeric field without ``knob(..., low=..)`` would take any value unchecked: a new one fails here."""
    from learners.adapters import get_adapter, list_adapters
    from populations.specs import CoOptBudget

    configs = [make_config(name) for name in list_learners()] + [CoOptBudget()]
    configs += [get_adapter(name).config_class(**({"kl_coeff": 0.1} if name == "algorithm2" else {})) for name in list_adapters()]
    undeclared = sorted({f"{type(c).__name__}.{f.name}" for c in configs for f in dataclasses.fields(c)
                         if _numeric(getattr(c, f.name)) and f.metadata.get("range") is None})
    assert undeclared == []
    assert len({type(c) for c in configs}) >= 12  # every learner's and adapter's config class, and the co-optimization budget's
