"""Replicates of the whole pipeline (``Preset.draws``): seed i trains on population draw i of its spec,
meets draw i + 1's humans as new people, and the table gathers the draws into one row per learner."""

import dataclasses
import json
import shutil

import numpy as np
import pytest

pytest.importorskip("torchrl")


def test_presets_with_draws_name_each_replicate_its_population():
    from experiments.presets import PRESETS, Preset, person_population, population_spec, preset_populations

    protocol = PRESETS["protocol"]
    assert protocol.draws and protocol.seeds == tuple(range(10)) and protocol.specs == ("reacher-far", "itch-d2", "bathing")
    populations = preset_populations(protocol, ("reacher-far", "itch-d2"), "/out")
    assert list(populations) == [f"{s}@{i}" for s in ("reacher-far", "itch-d2") for i in range(10)]
    assert populations["itch-d2@0"].endswith("populations/zoo/itch-d2")  # draw 0: the shipped build
    assert populations["itch-d2@3"].endswith("populations/zoo/draws/itch-d2@3")  # a draw the zoo ships
    assert populations["reacher-far@3"] == "/out/populations/reacher-far@3"  # one it does not: built under the run
    spec = population_spec(protocol, "reacher-far@3")
    assert (spec.name, spec.seeds, spec.human_action_penalties) == ("reacher-far@3", (3,), (0.5, 3.0))  # its own co-opt seed
    assert {label: config["window"] for label, (_, config) in protocol.variants.items() if "window" in config} == {
        "belief-w32": 32, "rnn-w32": 32,  # the long-window GRU beside the default one: issue 40's control
        "rma-param-w32": 32, "rma-adapter-partners-w32": 32,  # RMA's readers of 32 steps (candidate 8)
        "gate-return-w32": 32,  # the gate between GRUs of 32 steps (candidate 12)
        **{row: 32 for row in ("rma-teacher-m32", "rma-teacher-m32-partners", "reward-posterior-m32",
                               "reward-posterior-m32-partners", "reward-posterior-m32-partners-s2",
                               "reward-posterior-m32-partners-s2-i80", "reward-posterior-m32-partners-s2-rt",
                               "reward-posterior-m32-partners-s2-mode", "rma-teacher-m32-partners-h256",
                               "reward-posterior-m32-partners-s2-own11", "reward-posterior-m32-partners-s2-own20",
                               "reward-posterior-m32-partners-s2-own25",
                               "reward-posterior-m32-partners-s2-own50", "reward-posterior-m32-partners-s2-b12",
                               "reward-posterior-m32-partners-s2-own25-b12", "reward-posterior-m32-partners-s2-own25-b18",
                               "reward-posterior-m32-partners-s2-own25-b24", "reward-posterior-m32-partners-s2-own25-b12-h50",
                               "reward-posterior-m32-partners-s2-own25-b12-h50-bc0", "reward-posterior-m32-partners-s2-own25-p4",
                               "reward-posterior-m32-partners-s2-own25-p2", "reward-posterior-m32-partners-s2-own25-x10",
                               "reward-posterior-m32-partners-s2-own25-aa1")}}  # RMA's policies with a memory of 32 steps (candidate 21)
    assert protocol.variants["reward-posterior-m32-partners-s2-own25-b12-h50-bc0"][1].items() >= {  # candidate 26
        "human_action_bias": 0.12, "biased_share": 0.5, "biased_bc": 0.0, "partner_scenes": 0.375}.items()
    assert "gate-return-w32" in protocol.partner_draws and protocol.variants["rma-gate-both-a100"][1]["gate_labels"] == "both"
    partners_readers = {label for label, (_, config) in protocol.variants.items() if config.get("adapter_people") == "partners"}
    assert {"rma-adapter-partners-a300", "rma-adapter-partners-h256-a100"} <= partners_readers <= set(protocol.partner_draws)
    assert person_population(protocol, "itch-d2@9", 9) == "itch-d2@0" and person_population(PRESETS["standard"], "itch-d2", 0) is None
    screen = PRESETS["new-people-screen"]  # docs/new-people.md: longer memory, on the shipped draws 0-2
    assert screen.seeds == (0, 1, 2) and {label: config["window"] for label, (_, config) in screen.variants.items() if "window" in config} == {
        "rnn-w16": 16, "rnn-w32": 32, "palm-w16": 16, "palm-w32": 32, "belief-w32": 32}
    assert person_population(screen, "itch-d2@2", 2) == "itch-d2@0"
    assert all("zoo" in path for path in preset_populations(screen, ("itch-d2",), "/out").values())  # nothing to build
    with pytest.raises(ValueError, match="Preset.draws: expected seeds 0, 1, ..., n - 1 with n >= 2"):
        Preset(specs=("itch-d2",), seeds=(1, 2), draws=True)


def test_a_run_with_draws_trains_each_seed_on_its_draw_and_meets_the_next(mini_archive, tmp_path, monkeypatch):
    from experiments import pipeline
    from learners.api import load_policy
    from learners.evaluation import member_evaluation
    from populations.archive import Population

    out = tmp_path / "results"
    (out / "populations").mkdir(parents=True)
    shutil.copytree(mini_archive, out / "populations" / "itch-mini@0")  # draw 0: the session's build (co-opt seed 0)
    # draw 0 named as an archive that is not there: refused; --build-populations builds the preset's named
    # archives under out/populations instead (here draw 0's is there already, the session's build)
    preset = dataclasses.replace(pipeline.PRESETS["smoke"], learners=("mlp",), seeds=(0, 1), draws=True,
                                 archives={"itch-mini": str(tmp_path / "nowhere")})
    monkeypatch.setitem(pipeline.PRESETS, "draws", preset)
    with pytest.raises(FileNotFoundError, match=r"the archive of 'itch-mini' \(.*nowhere\) has no manifest.json"):
        pipeline.run_preset("draws", str(out), workers=1)
    with pytest.raises(ValueError, match=r"draws: \[2\] not among the preset's; expected some of \[0, 1\]"):
        pipeline.run_preset("draws", str(out), workers=1, draws=(1, 2))
    with pytest.raises(ValueError, match="draws: preset 'smoke' has no population draws"):
        pipeline.run_preset("smoke", str(out), workers=1, draws=(0,))
    # a screen of one replicate: draw 1's job alone, meeting draw 0's people; then the rest of the run
    screen = pipeline.run_preset("draws", str(out), workers=1, build_populations=True, draws=(1,))
    assert sorted(p.parent.name for p in (out / "runs").glob("*/*/evaluation.json")) == ["mlp-s1"]
    assert {r["draws"] == ["itch-mini@1"] for r in screen["rows"] if r["robot"] == "mlp"} == {True}
    # its new people's references ran with it (draw 0's, which normalize its OOD-person scores)
    assert (out / "populations" / "itch-mini@0.expert.json").is_file()
    assert [r["seeds"] for r in screen["rows"] if r["robot"] == "mlp" and r["split"] == "OOD-person"] == [1]
    report = pipeline.run_preset("draws", str(out), workers=1, build_populations=True)
    assert not (tmp_path / "nowhere").exists()

    manifest = json.loads((out / "populations" / "itch-mini@1" / "manifest.json").read_text())
    assert manifest["spec"]["seeds"] == [1] and manifest["spec"]["name"] == "itch-mini@1"
    first = json.loads((out / "populations" / "itch-mini@0" / "manifest.json").read_text())
    assert set(first["files"].values()).isdisjoint(manifest["files"].values())  # another draw: other networks

    for seed, own, other in ((0, "itch-mini@0", "itch-mini@1"), (1, "itch-mini@1", "itch-mini@0")):
        run = out / "runs" / own / f"mlp-s{seed}"
        evaluation = json.loads((run / "evaluation.json").read_text())
        assert evaluation["person_draw"] == other
        people = Population.load(str(out / "populations" / other))
        again = member_evaluation(people, people.members("train"), load_policy(str(run)), 1, seed=seed)
        assert evaluation["person"]["returns"] == pytest.approx(again.returns.tolist())  # the other draw's train humans
        assert len(evaluation["person_test"]["returns"]) == len(people.members("test"))

    rows = {(r["robot"], r["split"]): r for r in report["rows"]}
    for split in ("IND", "OOD", "OOD-person", "OOD-both"):
        assert rows[("mlp", split)]["seeds"] == 2 and rows[("mlp", split)]["draws"] == ["itch-mini@0", "itch-mini@1"]
    for split in ("IND", "OOD"):  # each draw's references: one run per draw, each normalized by itself
        assert rows[("expert", split)]["seeds"] == 2 and rows[("expert", split)]["pooled_mean"] == pytest.approx(1.0)
    # OOD-person: each seed's returns against the other draw's zero and expert
    zero = {d: json.loads((out / "populations" / f"{d}.zero.json").read_text()) for d in ("itch-mini@0", "itch-mini@1")}
    expert = {d: json.loads((out / "populations" / f"{d}.expert.json").read_text()) for d in ("itch-mini@0", "itch-mini@1")}
    expected = []
    for seed, own, other in ((0, "itch-mini@0", "itch-mini@1"), (1, "itch-mini@1", "itch-mini@0")):
        learned = np.mean(json.loads((out / "runs" / own / f"mlp-s{seed}" / "evaluation.json").read_text())["person"]["returns"])
        floor, top = np.mean(zero[other]["train"]["returns"]), np.mean(expert[other]["train"]["returns"])
        expected.append((learned - floor) / (top - floor))
    assert rows[("mlp", "OOD-person")]["pooled_mean"] == pytest.approx(np.mean(expected))
    text = (out / "results.md").read_text()
    assert "OOD-person norm. mean return" in text and "OOD-both norm. mean return" in text and "### itch-mini@1" in text


def test_draws_on_the_command_line_are_replicate_numbers():
    import argparse

    from experiments.cli import draw_list

    assert draw_list("0, 2") == (0, 2)
    for text in ("one", ","):
        with pytest.raises(argparse.ArgumentTypeError, match="draw number"):
            draw_list(text)
