"""A parallel ``reproduce`` killed after some jobs finished: the rerun trains only the rest, and the
table equals an uninterrupted run's."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip("torchrl")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _results_dir(tmp_path, name, mini_archive):
    out = tmp_path / name
    (out / "populations").mkdir(parents=True)
    shutil.copytree(mini_archive, out / "populations" / "itch-mini")  # reuse the session's population
    return out


def _finished(out):
    runs = out / "runs" / "itch-mini"
    return sorted(p.parent.name for p in runs.glob("*/evaluation.json")) if runs.exists() else []


@pytest.mark.slow  # CI runs it with the slow ones (the default suite's 6-minute budget)
def test_killed_parallel_reproduce_resumes_at_job_granularity(mini_archive, smoke_run, tmp_path, monkeypatch):
    import learners.rl.jobs
    from experiments.pipeline import run_preset

    single, uninterrupted = smoke_run  # the suite's one-process run: what the killed and resumed run must give back
    killed = _results_dir(tmp_path, "killed", mini_archive)
    command = [sys.executable, "-m", "assistive_marl.cli", "reproduce", "--preset", "smoke", "--out", str(killed), "--workers", "2"]
    proc = subprocess.Popen(command, cwd=ROOT, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None and not _finished(killed):
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)  # to the main process only, as kill or a scheduler's time limit sends it
    assert proc.wait(timeout=30) == 128 + signal.SIGTERM
    if sys.platform.startswith("linux"):  # its pool's workers stopped with it
        from test_reliability import _alive_in_group, _wait_for

        _wait_for(lambda: not _alive_in_group(proc.pid), 10, "the run's workers to exit")
    done = _finished(killed)
    assert done and len(done) < 3, f"expected the kill between the first and the last job, finished: {done}"
    for name in done:  # trained in the killed run's pool of two processes: the one-process run's weights and evaluations
        for path in sorted((killed / "runs" / "itch-mini" / name).rglob("*")):
            if path.suffix == ".safetensors":
                assert path.read_bytes() == (single / path.relative_to(killed)).read_bytes(), path
            elif path.name == "evaluation.json":
                one, two = json.loads(path.read_text()), json.loads((single / path.relative_to(killed)).read_text())
                facts = ("peak_rss_mb", "peak_rss_scope", "job_seconds", "train_seconds", "evaluation_seconds")  # of the run, not its results
                assert {k: v for k, v in one.items() if k not in facts} == {k: v for k, v in two.items() if k not in facts}, path
                assert one["machine"]["cores"] == os.cpu_count() and one["job_seconds"] > 0 and one["evaluation_seconds"] > 0
    stamps = {name: (killed / "runs" / "itch-mini" / name / "evaluation.json").stat().st_mtime_ns for name in done}
    logs = {name: (killed / "runs" / "itch-mini" / name / "log.csv").read_bytes() for name in done}

    killed_timing = json.loads((killed / "timing.json").read_text())  # written as the stages go, not only at the end
    assert "populations" in killed_timing
    snapshot = run_preset("smoke", str(killed), tables_only=True)  # the finished jobs' table; nothing trained
    assert json.loads((killed / "timing.json").read_text()) == killed_timing  # a snapshot adds no time
    assert _finished(killed) == done
    assert {r["robot"] for r in snapshot["rows"]} & {"palm", "rnn", "mlp"} == {name.rsplit("-s", 1)[0] for name in done}

    pooled = []  # the jobs handed to the pool: the finished ones are read, so the bar's ETA counts work only
    real_call = learners.rl.jobs._call

    def recording_call(job):
        pooled.append(job.key)
        return real_call(job)

    monkeypatch.setattr(learners.rl.jobs, "_call", recording_call)
    resumed = run_preset("smoke", str(killed), workers=1)
    assert sorted(key.robot for key in pooled if key.seed is not None) == sorted(
        {"palm", "rnn", "mlp"} - {name.rsplit("-s", 1)[0] for name in done})
    assert _finished(killed) == ["mlp-s0", "palm-s0", "rnn-s0"]
    for name in done:  # finished jobs were not run again
        assert (killed / "runs" / "itch-mini" / name / "evaluation.json").stat().st_mtime_ns == stamps[name]
        assert (killed / "runs" / "itch-mini" / name / "log.csv").read_bytes() == logs[name]
    assert resumed["rows"] == uninterrupted["rows"]
    this_run = resumed["timing"]["training and evaluation"] - killed_timing.get("training and evaluation", 0.0)
    assert this_run > 0  # the killed invocation's time, then the resumed one's, summed
    assert (killed / "results.csv").read_text() == (single / "results.csv").read_text()
    assert "Learner jobs by the CPU that trained and evaluated them: " in (killed / "results.md").read_text()


def test_a_run_of_some_rows_writes_the_tables_of_the_whole_directory(smoke_run, tmp_path):
    """A run of one row (finished, so nothing trains) in the smoke run's directory: its tables are the
    whole directory's, every row of it; ``tables_only`` with the row shows that row alone."""
    from experiments.pipeline import run_preset

    single, uninterrupted = smoke_run
    copy = tmp_path / "copy"
    shutil.copytree(single, copy)
    (copy / "results.csv").unlink()
    report = run_preset("smoke", str(copy), workers=1, learners=("mlp",))
    assert report["rows"] == uninterrupted["rows"]
    assert (copy / "results.csv").read_text() == (single / "results.csv").read_text()
    part = run_preset("smoke", str(copy), tables_only=True, learners=("mlp",))
    assert {r["robot"] for r in part["rows"] if r["kind"] == "learner"} == {"mlp"}


@pytest.mark.slow  # CI runs it with the slow ones (the default suite's 6-minute budget)
def test_ray_backend_ships_files_and_gives_the_same_table(mini_archive, tmp_path, ray_cluster):
    from learners.rl.jobs import read_tree, write_tree
    from experiments.pipeline import run_preset

    tree = {"a.txt": b"1", "sub/b.bin": b"\x00\x01"}
    write_tree(str(tmp_path / "tree"), tree)
    assert read_tree(str(tmp_path / "tree")) == tree
    write_tree(str(tmp_path / "file.json"), {"": b"{}"})
    assert read_tree(str(tmp_path / "file.json")) == {"": b"{}"}

    local = _results_dir(tmp_path, "local", mini_archive)
    on_ray = _results_dir(tmp_path, "ray", mini_archive)
    # a half-done directory: one finished job's output must travel to (and back from) its task unchanged
    expected = run_preset("smoke", str(local), workers=1, learners=("mlp", "rnn"))
    shutil.copytree(local / "runs" / "itch-mini" / "mlp-s0", on_ray / "runs" / "itch-mini" / "mlp-s0")
    got = run_preset("smoke", str(on_ray), workers=2, learners=("mlp", "rnn"), backend="ray", address=ray_cluster)
    assert got["rows"] == expected["rows"]
    for name in ("checkpoints/latest.json", "log.csv", "evaluation.json", "learner.json"):
        assert (on_ray / "runs" / "itch-mini" / "rnn-s0" / name).exists()
    assert (on_ray / "populations" / "itch-mini.zero.json").exists()


def test_an_exported_results_directory_resumes_elsewhere(mini_archive, tmp_path):
    """``export`` copies the finished jobs (latest checkpoint only) and what they were normalized by; a
    reproduce on the copy reads them, runs only the job that had not finished, and writes the table
    the whole run wrote."""
    from experiments.pipeline import run_preset
    from experiments.records import export_results

    whole = _results_dir(tmp_path, "whole", mini_archive)
    run_preset("smoke", str(whole), workers=1, learners=("mlp", "rnn"))
    (whole / "runs" / "itch-mini" / "rnn-s0" / "evaluation.json").rename(tmp_path / "rnn-evaluation.json")  # as if still running
    carried = tmp_path / "carried"
    (whole / "runs" / "itch-mini" / "mlp-s0" / "log.csv.123.partial").write_text("half")  # a writer killed mid-file
    adapter = whole / "runs" / "itch-mini" / "mlp-s0" / "adapter"  # a second stage's own run folder, as RMA's
    shutil.copytree(whole / "runs" / "itch-mini" / "mlp-s0" / "checkpoints", adapter / "checkpoints")
    (adapter / "learner.json").write_text("{}")
    assert export_results(str(whole), str(carried)) == {"finished jobs": 1, "unfinished jobs copied": 0,
                                                        "unfinished jobs left behind": 1}
    from assistive_marl.cli import main

    assert main(["export", str(whole), str(tmp_path / "again")]) == 0  # the command line's way to the same copy
    assert sorted(p.relative_to(tmp_path / "again") for p in (tmp_path / "again").rglob("*")) == \
        sorted(p.relative_to(carried) for p in carried.rglob("*"))
    mlp = carried / "runs" / "itch-mini" / "mlp-s0"
    kept = sorted(p.name for p in (mlp / "checkpoints").iterdir())
    assert kept == ["ckpt-00000002.json", "ckpt-00000002.safetensors", "latest.json"]  # the older checkpoint stays behind
    assert not (carried / "runs" / "itch-mini" / "rnn-s0").exists()
    assert not (mlp / "log.csv.123.partial").exists() and (mlp / "log.csv").exists()
    assert (mlp / "adapter" / "learner.json").exists() and sorted(p.name for p in (mlp / "adapter" / "checkpoints").iterdir()) == kept
    assert (carried / "populations" / "itch-mini" / "manifest.json").exists() and (carried / "populations" / "itch-mini.zero.json").exists()
    assert not (carried / "populations" / "itch-mini.runs").exists()  # the archive itself travels, not its build
    stamp = (mlp / "evaluation.json").stat().st_mtime_ns
    (tmp_path / "rnn-evaluation.json").rename(whole / "runs" / "itch-mini" / "rnn-s0" / "evaluation.json")
    run_preset("smoke", str(carried), workers=1, learners=("mlp", "rnn"))
    assert (mlp / "evaluation.json").stat().st_mtime_ns == stamp  # read, not run again
    assert (carried / "results.csv").read_text() == (whole / "results.csv").read_text()
    assert not (carried / "populations" / "itch-mini.runs").exists()  # nothing was built again
    with pytest.raises(ValueError, match="not a results directory"):
        export_results(str(tmp_path / "nothing"), str(tmp_path / "dest"))


def test_an_exported_unfinished_job_resumes_from_its_checkpoint(mini_archive, tmp_path):
    """``export --unfinished`` carries a job cut off mid-training with its latest checkpoint; reproduce
    on the copy resumes it there (not from nothing) and gets the uninterrupted run's table; a later
    export of the finished job replaces the carried checkpoint rather than keeping both."""
    from assistive_marl.cli import main
    from experiments.pipeline import run_preset

    whole = _results_dir(tmp_path, "whole", mini_archive)
    run_preset("smoke", str(whole), workers=1, learners=("mlp",))
    job = whole / "runs" / "itch-mini" / "mlp-s0"
    steps = sorted(int(p.stem.split("-")[1]) for p in (job / "checkpoints").glob("ckpt-*.json"))
    assert len(steps) == 2, steps  # the last two are kept: point at the older, as if cut off there
    cut = tmp_path / "cut"
    shutil.copytree(whole, cut)
    cut_job = cut / "runs" / "itch-mini" / "mlp-s0"
    (cut_job / "evaluation.json").unlink()
    (cut_job / "checkpoints" / "latest.json").write_text(json.dumps({"step": steps[0], "name": f"ckpt-{steps[0]:08d}"}))
    for suffix in (".json", ".safetensors"):
        (cut_job / "checkpoints" / f"ckpt-{steps[1]:08d}{suffix}").unlink()

    carried = tmp_path / "carried"
    assert main(["export", str(cut), str(tmp_path / "left")]) == 0  # without --unfinished the job stays behind
    assert not (tmp_path / "left" / "runs" / "itch-mini" / "mlp-s0").exists()
    assert main(["export", "--unfinished", str(cut), str(carried)]) == 0
    carried_job = carried / "runs" / "itch-mini" / "mlp-s0"
    assert sorted(p.name for p in (carried_job / "checkpoints").iterdir()) == \
        [f"ckpt-{steps[0]:08d}.json", f"ckpt-{steps[0]:08d}.safetensors", "latest.json"]
    assert not (carried_job / "evaluation.json").exists()

    run_preset("smoke", str(carried), workers=1, learners=("mlp",))
    evaluation = json.loads((carried_job / "evaluation.json").read_text())
    assert evaluation["resumed_from_step"] == steps[0] and evaluation["train_seconds"] > 0
    assert json.loads((job / "evaluation.json").read_text())["resumed_from_step"] == 0  # the uninterrupted job
    assert (carried / "results.csv").read_text() == (whole / "results.csv").read_text()
    for path in sorted(job.rglob("*.safetensors")):  # resumed mid-way, the same final weights
        assert path.read_bytes() == (carried_job / path.relative_to(job)).read_bytes(), path

    again = tmp_path / "again"  # unfinished, then finished: the finished export replaces the carried checkpoint
    assert main(["export", "--unfinished", str(cut), str(again)]) == 0
    assert main(["export", "--unfinished", str(whole), str(again)]) == 0
    assert sorted(p.name for p in (again / "runs" / "itch-mini" / "mlp-s0" / "checkpoints").iterdir()) == \
        [f"ckpt-{steps[1]:08d}.json", f"ckpt-{steps[1]:08d}.safetensors", "latest.json"]
    assert main(["export", "--unfinished", str(cut), str(again)]) == 0  # an unfinished copy never goes over a finished one
    assert (again / "runs" / "itch-mini" / "mlp-s0" / "evaluation.json").exists()


def test_a_jobs_training_time_counts_every_phase_and_member(tmp_path):
    from experiments.pipeline import training_seconds

    def log(path, *seconds):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("iteration,seconds\n" + "".join(f"{i},{s}\n" for i, s in enumerate(seconds)))

    log(tmp_path / "log.csv", 1, 2)  # phase 1
    log(tmp_path / "adapter_log.csv", 3)  # RMA's phase 2
    log(tmp_path / "own" / "log.csv", 4)  # a gate's members, each with its two phases, and its classifier
    log(tmp_path / "own" / "adapter_log.csv", 5)
    log(tmp_path / "gate" / "log.csv", 6)
    (tmp_path / "gate" / "notes.csv").write_text("iteration,seconds\n0,100\n")  # not a training log
    assert training_seconds(str(tmp_path)) == pytest.approx(21.0)
    log(tmp_path / "strangers" / "log.csv", 4)  # the own member's phase 1, copied (copy_training): it ran once
    log(tmp_path / "strangers" / "adapter_log.csv", 7)  # its own phase 2 ran
    assert training_seconds(str(tmp_path)) == pytest.approx(28.0)


def test_a_composite_jobs_resume_names_its_members_checkpoints(tmp_path):
    import torch

    from experiments.pipeline import resumed_steps
    from learners.rl.checkpoint import save_checkpoint

    assert resumed_steps(str(tmp_path / "fresh")) == (0, {})
    module = torch.nn.Linear(1, 1)
    save_checkpoint(str(tmp_path / "own" / "checkpoints"), 10, {"m": module}, {}, {})
    save_checkpoint(str(tmp_path / "own" / "adapter"), 3, {"m": module}, {}, {})  # phase 2's: not a member's training
    (tmp_path / "strangers").mkdir()  # a member not started yet
    assert resumed_steps(str(tmp_path)) == (0, {"own": 10})
    save_checkpoint(str(tmp_path / "checkpoints"), 4, {"m": module}, {}, {})
    assert resumed_steps(str(tmp_path)) == (4, {"own": 10})

