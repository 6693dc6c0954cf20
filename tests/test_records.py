"""``export`` on a results directory made by hand (no training): which files of a job travel."""

import json

import pytest

from experiments.records import export_results


def _job(root, name, steps, finished):
    job = root / "runs" / "spec" / name
    (job / "checkpoints").mkdir(parents=True)
    for step in steps:
        for suffix in (".json", ".safetensors"):
            (job / "checkpoints" / f"ckpt-{step:08d}{suffix}").write_text(f"{name} {step}")
    (job / "checkpoints" / "latest.json").write_text(json.dumps({"step": steps[-1], "name": f"ckpt-{steps[-1]:08d}"}))
    (job / "log.csv").write_text("iteration,seconds\n0,1.5\n")
    (job / "learner.json").write_text("{}")
    if finished:
        (job / "evaluation.json").write_text("{}")
    return job


def _files(job):
    return sorted(str(p.relative_to(job)) for p in job.rglob("*") if p.is_file())


@pytest.fixture
def results(tmp_path):
    out = tmp_path / "out"
    _job(out, "done-s0", [10, 20], finished=True)
    _job(out, "running-s0", [30, 40], finished=False)
    (out / "populations").mkdir()
    (out / "populations" / "spec.zero.json").write_text("{}")
    (out / "timing.json").write_text("{}")
    return out


def test_no_weights_leaves_finished_checkpoints_behind_but_not_unfinished_ones(results, tmp_path):
    dest = tmp_path / "dest"
    counts = export_results(str(results), str(dest), unfinished=True, weights=False)
    assert counts == {"finished jobs": 1, "unfinished jobs copied": 1, "unfinished jobs left behind": 0}
    assert _files(dest / "runs" / "spec" / "done-s0") == ["evaluation.json", "learner.json", "log.csv"]
    assert _files(dest / "runs" / "spec" / "running-s0") == [  # the latest checkpoint only: what resuming needs
        "checkpoints/ckpt-00000040.json", "checkpoints/ckpt-00000040.safetensors", "checkpoints/latest.json",
        "learner.json", "log.csv"]
    assert (dest / "populations" / "spec.zero.json").exists() and (dest / "timing.json").exists()


def test_a_finished_export_replaces_the_checkpoint_of_its_unfinished_export(results, tmp_path):
    dest = tmp_path / "dest"
    job = results / "runs" / "spec" / "done-s0"
    (job / "evaluation.json").rename(tmp_path / "evaluation.json")  # still running at the first export
    export_results(str(results), str(dest), unfinished=True)
    carried = dest / "runs" / "spec" / "done-s0"
    assert "checkpoints/ckpt-00000020.json" in _files(carried)
    (tmp_path / "evaluation.json").rename(job / "evaluation.json")
    for step in (10, 20):  # it went on to step 30 and finished
        for suffix in (".json", ".safetensors"):
            (job / "checkpoints" / f"ckpt-{step:08d}{suffix}").unlink()
    for suffix in (".json", ".safetensors"):
        (job / "checkpoints" / f"ckpt-00000030{suffix}").write_text("done-s0 30")
    (job / "checkpoints" / "latest.json").write_text(json.dumps({"step": 30, "name": "ckpt-00000030"}))
    export_results(str(results), str(tmp_path / "light"), weights=False)
    export_results(str(results), str(dest))  # with weights: the latest replaces the carried one
    assert [f for f in _files(carried) if f.startswith("checkpoints/")] == [
        "checkpoints/ckpt-00000030.json", "checkpoints/ckpt-00000030.safetensors", "checkpoints/latest.json"]
    assert json.loads((carried / "checkpoints" / "latest.json").read_text())["step"] == 30
    export_results(str(results), str(dest), weights=False)  # without: no stale checkpoint is left to load as the policy
    assert _files(carried) == ["evaluation.json", "learner.json", "log.csv"]
    (job / "evaluation.json").unlink()  # the source job started again: its unfinished state never replaces a finished copy
    assert export_results(str(results), str(dest), unfinished=True)["unfinished jobs left behind"] == 1
    assert _files(carried) == ["evaluation.json", "learner.json", "log.csv"]


def test_latent_figures_skip_a_finished_run_without_its_weights(mini_archive, tmp_path, caplog):
    """A job exported with --no-weights reads as finished; the latent figure is skipped, not a crash."""
    from experiments.pipeline import _latent_figures

    run = tmp_path / "runs" / "palm-s0"
    run.mkdir(parents=True)
    (run / "evaluation.json").write_text("{}")
    assert _latent_figures(mini_archive, str(tmp_path / "runs"), ("palm",), 0, episodes=1) == {}
    assert "its weights are not here" in caplog.text
