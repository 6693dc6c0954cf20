"""Nothing lost when runs collide, crash or get killed, on real processes and real signals: one writer
per directory (a lock), a killed run stops whole (nothing left alive), kill points at chosen writes
(SIGKILL, not a raised error) resume without a lost or repeated step, corrupt pointers and result
files are read past, and orphans of interrupted writes are cleaned and never exported."""

import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import threading
import time

import pytest

from assistive_marl.files import KILL_AT_WRITE_VARIABLE, PARTIAL_SUFFIX, atomic_path, remove_orphans, write_atomic
from assistive_marl.locks import DirectoryBusy, directory_lock, lock_path

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")

HOLD = ("import sys, time\n"
        "from assistive_marl.locks import directory_lock\n"
        "with directory_lock(sys.argv[1], 'reproduce --preset smoke'):\n"
        "    print('held', flush=True)\n"
        "    time.sleep(600)\n")


def _cli(*args, env=None, timeout=120):
    return subprocess.run([sys.executable, "-m", "assistive_marl.cli", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, env=env)


def _stat(pid) -> list[str] | None:
    """/proc/PID/stat's fields after the command name (state first, then ppid, pgrp), None if gone."""
    try:
        with open(f"/proc/{pid}/stat", encoding="utf-8") as handle:
            return handle.read().rsplit(")", 1)[1].split()
    except OSError:
        return None


def _running() -> dict[int, list[str]]:
    """The stat fields of every process that runs (zombies, which run nothing, left out)."""
    stats = {int(pid): _stat(pid) for pid in filter(str.isdigit, os.listdir("/proc"))}
    return {pid: fields for pid, fields in stats.items() if fields and fields[0] != "Z"}


def _alive_in_group(group: int) -> list[int]:
    """The processes of a process group still running."""
    return [pid for pid, fields in _running().items() if int(fields[2]) == group]


def _wait_for(predicate, timeout: float, what: str):
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def test_a_directory_has_one_writer_and_a_dead_holders_lock_is_taken_over(tmp_path, mini_archive, capsys):
    from assistive_marl.cli import main

    out = tmp_path / "results"
    source = tmp_path / "source"
    (source / "runs").mkdir(parents=True)  # a results directory to export from
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        for command in (["reproduce", "--preset", "smoke", "--out", str(out)],
                        ["export", str(source), str(out)],
                        ["train", "mlp", "--population", str(mini_archive), "--out", str(out)]):
            started = time.perf_counter()
            assert main(command) == 2  # the command line's own entry, in this process: the holder is another
            line = capsys.readouterr().err.strip()
            assert "\n" not in line and f"in use by pid {holder.pid} (reproduce --preset smoke, since " in line, line
            assert time.perf_counter() - started < 30  # at once: refused before any work
        assert not out.exists()  # nothing was written into the directory
        with pytest.raises(DirectoryBusy, match=f"pid {holder.pid}"):  # in this process too
            with directory_lock(str(out)):
                pass
    finally:
        holder.kill()  # SIGKILL: the holder never releases; the kernel drops its lock
        holder.wait()
    with directory_lock(str(out), "test") as path:  # taken over, no stale-lock cleanup needed
        assert json.loads(open(path, encoding="utf-8").read())["pid"] == os.getpid()
        with pytest.raises(DirectoryBusy, match=f"pid {os.getpid()} \\(test, since "):
            with directory_lock(str(out)):  # a second taker in the same process is refused as well
                pass
    assert not os.path.exists(lock_path(str(out)))  # released: the file goes with the lock


def test_populate_on_a_busy_archive_is_refused(tmp_path):
    archive = tmp_path / "itch-mini"
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(archive)], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        refused = _cli("populate", "itch-mini", "--out", str(archive))
        assert refused.returncode == 2 and f"in use by pid {holder.pid}" in refused.stderr, refused.stderr
        assert not archive.exists() and not (tmp_path / "itch-mini.runs").exists()
    finally:
        holder.kill()
        holder.wait()


def _smoke_results(tmp_path, name, mini_archive):
    out = tmp_path / name
    (out / "populations").mkdir(parents=True)
    shutil.copytree(mini_archive, out / "populations" / "itch-mini")  # the session's population: training starts at once
    return out


def _workers_running(group: int):
    return len(_alive_in_group(group)) >= 3 and _alive_in_group(group)  # the main process and both pool workers


@linux_only
@pytest.mark.parametrize("sig", [signal.SIGINT])  # SIGTERM: test_reproduce_resume.py's kill, then the resume
def test_a_stopped_reproduce_leaves_nothing_alive(sig, tmp_path, mini_archive):
    out = _smoke_results(tmp_path, f"stopped-{sig.name}", mini_archive)
    command = [sys.executable, "-m", "assistive_marl.cli", "reproduce", "--preset", "smoke", "--out", str(out), "--workers", "2"]
    # the signal's default disposition in the run: a suite started in the background of a script inherits SIGINT
    # ignored (as every such command does, which then rightly ignores it)
    proc = subprocess.Popen(command, cwd=ROOT, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(sig, signal.SIG_DFL))
    try:
        _wait_for(lambda: _workers_running(proc.pid), 120, "the pool's workers")
        _wait_for(lambda: list(out.glob("runs/*/*/checkpoints/latest.json")), 120, "a first checkpoint")
        proc.send_signal(sig)  # to the main process only, as kill or a scheduler sends it
        started = time.time()
        try:
            code = proc.wait(timeout=30)
        except subprocess.TimeoutExpired:  # stuck: its threads' stacks (the command line's SIGUSR1) in the failure
            proc.send_signal(signal.SIGUSR1)
            time.sleep(2)
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail(f"{sig.name} did not stop the run in 30 s; its stacks:\n{proc.stderr.read()[-12000:]}")
        assert code == 128 + sig
        _wait_for(lambda: not _alive_in_group(proc.pid), 10, "every process of the run to exit")
        assert time.time() - started < 15
        assert f"stopped by {sig.name}" in proc.stderr.read()
    finally:
        with_pids = _alive_in_group(proc.pid)
        if with_pids:
            os.killpg(proc.pid, signal.SIGKILL)
    for pointer in out.glob("runs/*/*/checkpoints/latest.json"):  # each checkpoint whole: it loads
        from learners.rl.checkpoint import checkpoint_extra

        assert checkpoint_extra(str(pointer.parent))["learner"]
    assert not os.path.exists(lock_path(str(out)))


@linux_only
def test_workers_of_a_killed_main_process_exit(tmp_path, mini_archive):
    out = _smoke_results(tmp_path, "orphaned", mini_archive)
    command = [sys.executable, "-m", "assistive_marl.cli", "reproduce", "--preset", "smoke", "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(command, cwd=ROOT, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for(lambda: _workers_running(proc.pid), 120, "the pool's workers")
        proc.kill()  # SIGKILL: no handler runs; the workers learn of it from the parent-death signal
        proc.wait()
        _wait_for(lambda: not _alive_in_group(proc.pid), 10, "the orphaned workers to exit")
    finally:
        if _alive_in_group(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)


TRAIN = ("import sys\n"
         "from learners.api import get_learner, make_config\n"
         "from populations.archive import Population\n"
         "cfg = make_config('mlp', {'iterations': int(sys.argv[3]), 'num_envs': 4, 'epochs': 1, 'minibatches': 2, 'checkpoint_every': 1})\n"
         "get_learner('mlp')(cfg).train(Population.load(sys.argv[1]), sys.argv[2])\n")


@pytest.mark.parametrize("point", ["3:ckpt-", pytest.param("3:latest.json", marks=pytest.mark.slow)])  # checkpoint 2: its
# tensors, its pointer (the pointer with the slow ones, which CI runs: the default suite's 6-minute budget)
def test_a_run_killed_at_a_write_resumes_without_losing_or_repeating_a_step(point, tmp_path, mini_archive):
    """SIGKILL at the chosen write (its temporary file written, not yet renamed): the rerun removes the
    orphan, resumes from the last whole checkpoint, keeps the rows before it as they were timed (a
    restart from step 0 would time them again) and logs every step once."""
    from learners.rl.checkpoint import latest_pointer
    from learners.rl.logger import read_log

    run_dir = tmp_path / "run"
    env = {**os.environ, KILL_AT_WRITE_VARIABLE: point}
    killed = subprocess.run([sys.executable, "-c", TRAIN, mini_archive, str(run_dir), "6"], cwd=ROOT, env=env,
                            capture_output=True, timeout=300)
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-2000:]
    assert list(run_dir.rglob("*" + PARTIAL_SUFFIX))  # the kill left the write's temporary file
    step = latest_pointer(str(run_dir / "checkpoints"))["step"]
    assert 1 <= step < 6
    before = [row for row in read_log(str(run_dir / "log.csv")) if int(row["iteration"]) < step]
    assert len(before) == step
    resumed = subprocess.run([sys.executable, "-c", TRAIN, mini_archive, str(run_dir), "6"], cwd=ROOT,
                             capture_output=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    rows = read_log(str(run_dir / "log.csv"))
    assert [int(r["iteration"]) for r in rows] == list(range(6))
    assert rows[:step] == before  # the killed run's rows, their recorded seconds included
    assert not list(run_dir.rglob("*" + PARTIAL_SUFFIX))
    assert latest_pointer(str(run_dir / "checkpoints"))["step"] == 6


def test_a_corrupt_pointer_or_checkpoint_falls_back_to_the_one_before(tmp_path, caplog):
    import torch

    from learners.rl.checkpoint import LATEST, latest_pointer, load_checkpoint, save_checkpoint

    module = torch.nn.Linear(2, 2)
    for step in (1, 2, 3):
        with torch.no_grad():
            module.weight.fill_(step)
        save_checkpoint(str(tmp_path), step, {"m": module}, {}, {"step": step})
    assert sorted(p.name for p in tmp_path.glob("ckpt-*.json")) == ["ckpt-00000002.json", "ckpt-00000003.json"]
    (tmp_path / LATEST).write_text('{"step": 3, "na')  # truncated
    with caplog.at_level(logging.WARNING):
        assert latest_pointer(str(tmp_path)) == {"step": 3, "name": "ckpt-00000003"}
    assert "latest.json: unreadable" in caplog.text
    (tmp_path / "ckpt-00000003.safetensors").write_bytes(b"\x00" * 7)  # and the newest checkpoint cut short
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        step, extra = load_checkpoint(str(tmp_path), {"m": module}, {})
    assert (step, extra) == (2, {"step": 2}) and float(module.weight[0, 0].detach()) == 2.0
    assert "ckpt-00000003: checkpoint unreadable" in caplog.text
    (tmp_path / "ckpt-00000002.json").write_text("{")
    with pytest.raises(ValueError, match="no readable checkpoint"):
        load_checkpoint(str(tmp_path), {"m": module}, {})


def test_a_corrupt_result_file_reruns_its_job(tmp_path, caplog):
    from learners.rl.jobs import Job, JobKey, run_jobs

    output = tmp_path / "job.json"
    output.write_text('{"score": 0.')  # truncated by something outside the atomic writer
    job = Job(JobKey("spec", "robot", 0), _write_result, str(output))
    with caplog.at_level(logging.WARNING):
        assert not job.done()
    assert "result unreadable" in caplog.text
    assert run_jobs([job], 1, "test", progress=False) == {job.key: {"score": 1.0}}
    assert job.done() and job.read() == {"score": 1.0}


def _write_result(output: str) -> dict:
    write_atomic(output, json.dumps({"score": 1.0}))
    return {"score": 1.0}


def test_a_tree_from_a_node_is_written_with_its_result_last(tmp_path, monkeypatch):
    import learners.rl.jobs as jobs

    order = []
    real = jobs.write_atomic
    monkeypatch.setattr(jobs, "write_atomic", lambda path, blob, fsync=False: (order.append((os.path.basename(path), fsync)), real(path, blob)))
    jobs.write_tree(str(tmp_path), {"evaluation.json": b"{}", "checkpoints/ckpt.safetensors": b"x", "log.csv": b"a"},
                    last="evaluation.json", fsync=True)
    assert order[-1] == ("evaluation.json", True) and all(fsync for _, fsync in order) and len(order) == 3


def test_orphans_are_removed_and_never_exported(tmp_path, mini_archive):
    from experiments.records import export_results

    out = tmp_path / "results"
    run = out / "runs" / "itch-mini" / "mlp-s0"
    run.mkdir(parents=True)
    (run / "log.csv").write_text("iteration\n0\n")
    (run / ("log.csv.abc" + PARTIAL_SUFFIX)).write_text("half")
    staging = out / "populations" / "itch-mini.writing-xyz"
    shutil.copytree(mini_archive, staging)  # an interrupted archive write, manifest and all
    copied = export_results(str(out), str(tmp_path / "dest"), unfinished=True)
    assert copied["unfinished jobs copied"] == 1
    dest_files = {p.relative_to(tmp_path / "dest").as_posix() for p in (tmp_path / "dest").rglob("*") if p.is_file()}
    assert dest_files == {"runs/itch-mini/mlp-s0/log.csv"}
    removed = remove_orphans(str(out))
    assert sorted(os.path.basename(p) for p in removed) == ["itch-mini.writing-xyz", "log.csv.abc" + PARTIAL_SUFFIX]
    assert sorted(p.name for p in out.rglob("*") if p.is_file()) == ["log.csv"]


def test_an_archive_overwrite_puts_the_new_tree_in_place_before_the_old_goes(tmp_path, mini_archive, monkeypatch):
    import populations.archive as archive_module
    from populations.archive import Population, write_archive

    population = Population.load(mini_archive)
    target = tmp_path / "archive"
    shutil.copytree(mini_archive, target)
    seen = []
    real_rmtree = shutil.rmtree

    def watching_rmtree(path, *args, **kwargs):
        if archive_module.STAGING_MARK + "old-" in os.path.basename(str(path)):
            seen.append((target / "manifest.json").is_file())  # the new archive is already there
        return real_rmtree(path, *args, **kwargs)

    monkeypatch.setattr(archive_module.shutil, "rmtree", watching_rmtree)
    runs = population_runs(population, mini_archive)
    write_archive(str(target), population.spec, runs, overwrite=True)
    assert seen == [True]
    assert Population.load(str(target)).manifest["files"] == population.manifest["files"]
    assert sorted(os.listdir(tmp_path)) == ["archive"]  # nothing staged is left beside it


def population_runs(population, directory):
    from populations.archive import RunResult

    return [RunResult(run["id"], run["human_action_penalty"], run["seed"], os.path.join(directory, run["files"]["human"]),
                      os.path.join(directory, run["files"]["robot"]), run["networks"]["human"], run["networks"]["robot"],
                      run["stats"]) for run in population.manifest["runs"]]


def test_the_kill_point_counts_only_the_named_writes(tmp_path):
    code = ("import sys\n"
            "from assistive_marl.files import write_atomic\n"
            "for i in range(5):\n"
            "    write_atomic(sys.argv[1] + f'/a{i}.txt', 'a')\n"
            "    write_atomic(sys.argv[1] + f'/b{i}.txt', 'b')\n")
    done = subprocess.run([sys.executable, "-c", code, str(tmp_path)], cwd=ROOT, timeout=60,
                          env={**os.environ, KILL_AT_WRITE_VARIABLE: "3:b"})
    assert done.returncode == -signal.SIGKILL
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith(PARTIAL_SUFFIX)) == ["a0.txt", "a1.txt", "a2.txt", "b0.txt", "b1.txt"]
    assert [p.name.split(".")[0] for p in tmp_path.glob("*" + PARTIAL_SUFFIX)] == ["b2"]
    with atomic_path(str(tmp_path / "c.txt")) as partial:  # without the variable, nothing is killed
        open(partial, "w").write("c")
    assert (tmp_path / "c.txt").read_text() == "c"


def _descendants(root: int) -> set[int]:
    """Every running process below ``root`` in the process tree."""
    parents = {pid: int(fields[1]) for pid, fields in _running().items()}
    found, frontier = set(), {root}
    while frontier:
        frontier = {pid for pid, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def _alive(pids: set[int]) -> set[int]:
    return set(pids) & set(_running())


@linux_only
@pytest.mark.slow
def test_a_stopped_ray_run_leaves_no_task_or_cluster_process(tmp_path, mini_archive):
    """SIGTERM to the driver of a run on a Ray cluster it started: its tasks are cancelled and the
    cluster it started shut down; every process that was below it exits."""
    pytest.importorskip("ray")
    out = _smoke_results(tmp_path, "ray-stopped", mini_archive)
    command = [sys.executable, "-m", "assistive_marl.cli", "reproduce", "--preset", "smoke", "--out", str(out),
               "--workers", "2", "--backend", "ray"]
    proc = subprocess.Popen(command, cwd=ROOT, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: list(out.glob("runs/*/*/evaluation.json")), 180, "a first job done on Ray")
        below = _descendants(proc.pid)
        assert "ray::" in " ".join(_commands(below))  # the cluster's workers are among them
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 128 + signal.SIGTERM
        assert "stopped by SIGTERM" in proc.stderr.read()
        _wait_for(lambda: not _alive(below), 30, f"the run's {len(below)} Ray processes to exit")
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert not os.path.exists(lock_path(str(out)))


def _commands(pids: set[int]) -> list[str]:
    names = []
    for pid in pids:
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as handle:
                names.append(handle.read().replace(b"\0", b" ").decode(errors="replace"))
        except OSError:
            pass
    return names


class _Custom(Exception):
    pass


def _raise_custom(signum, frame):
    raise _Custom(signum)


@pytest.mark.skipif(threading.current_thread() is not threading.main_thread(), reason="signal handlers: main thread only")
@pytest.mark.parametrize("sig, handler, raised", [(signal.SIGINT, signal.default_int_handler, KeyboardInterrupt),
                                                  (signal.SIGTERM, _raise_custom, _Custom),
                                                  (signal.SIGTERM, lambda signum, frame: None, KeyboardInterrupt)])
def test_a_stop_signal_while_the_pool_runs_is_raised_once_its_block_ends(sig, handler, raised):
    """Inside the block the signal is only noted (the loop stops the workers from its own point); on
    leaving, it is raised again with the handler as it was, and a handler that returns still stops."""
    from learners.rl.jobs import _signals_deferred

    before = signal.signal(sig, handler)
    reached_the_end = False
    try:
        with pytest.raises(raised):
            with _signals_deferred() as received:
                os.kill(os.getpid(), sig)
                for _ in range(100):  # the handler runs in this thread at a bytecode boundary
                    if received:
                        break
                    time.sleep(0.01)
                assert received == [sig]
                reached_the_end = True
        assert reached_the_end
        assert signal.getsignal(sig) is handler
    finally:
        signal.signal(sig, before)
