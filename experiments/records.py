"""Carry a results directory to another machine: its finished jobs, small enough to commit.

A ``reproduce`` run at the paper's budget outlives a working session, and a session's machine may
not come back (the paper-core run lost 14 finished jobs that way). :func:`export_results` copies
what reading or resuming the run needs into ``dest``: every finished job's run directory (the job's
``evaluation.json`` is there) with only the latest checkpoint of each checkpoint folder (the
trained weights; the older one stays behind), the references' evaluations, the archives the run built (their
``.runs`` build directories stay behind) and ``timing.json`` (merged with ``dest``'s by invocation,
:mod:`experiments.timing`, so copies run side by side and exported into one count each invocation once). ``reproduce`` on ``dest``, with
the same preset, reads those jobs instead of running them and runs the rest. A job still running
(or killed) is left behind unless ``unfinished=True`` (``export --unfinished``): then its run
directory goes too, with its latest checkpoint, and ``reproduce`` on ``dest`` resumes it from that
checkpoint instead of from nothing, so a job cut off with its sitting keeps its iterations. Resumed
on another kind of machine, such a job is trained on two (its ``evaluation.json`` names the machine
that finished it and ``resumed_from_step``, the checkpoint it resumed from). A running job may be
exported: the checkpoint pointer is read once and written last, so the copy points at the
checkpoint it holds. With ``weights=False`` (``export --no-weights``) a finished job travels without
its checkpoints: its evaluation, log, learning curve and latent figure, all that the tables read, in
7-13 % of the space (the paper-core reacher's jobs: 47-78 KB against 0.35-0.67 MB), so a run of the
standard preset's 180 jobs can be committed; its policy cannot be loaded from the copy (nor its
latent figure drawn, if it was not yet). Unfinished jobs keep theirs. Every file is written whole
or not at all (``assistive_marl.files.atomic_path``), so an export killed half-way leaves ``dest``
readable, and exporting again updates it.
"""

from __future__ import annotations

import glob
import os
import shutil

from assistive_marl.files import PARTIAL_SUFFIX, STAGING_MARK, atomic_path, write_json_atomic
from assistive_marl.locks import directory_lock
from experiments.pipeline import EVALUATION
from experiments.timing import TIMING_FILE, merge_invocations, read_invocations, write_timing
from learners.rl.checkpoint import LATEST, latest_pointer

__all__ = ["export_results"]


def _copy(source: str, target: str) -> None:
    os.makedirs(os.path.dirname(target), exist_ok=True)
    with atomic_path(target) as partial:
        shutil.copyfile(source, partial)


def _copy_checkpoint(source: str, target: str) -> None:
    """A checkpoint folder's latest checkpoint, then its pointer as it was read (a running job may
    move the pointer on meanwhile: the copy still points at the checkpoint it holds)."""
    pointer = latest_pointer(source)
    name = pointer["name"]
    for file in (name + ".safetensors", name + ".json"):
        _copy(os.path.join(source, file), os.path.join(target, file))
    write_json_atomic(os.path.join(target, LATEST), pointer, indent=None)
    for stale in os.listdir(target):  # an earlier export's checkpoint (of the job then unfinished), now pointed past
        if stale.startswith("ckpt-") and os.path.splitext(stale)[0] != name:
            os.remove(os.path.join(target, stale))


def _copy_tree(source: str, target: str, last: str | None, weights: bool = True, leave: str | None = None) -> None:
    """A job's or archive's files, every sub-folder included (RMA keeps its adapter's run in one); a
    folder of checkpoints gives only its latest (none without ``weights``); a writer's temporary
    ``.partial`` file is never copied, nor ``leave``; ``last`` (the file that marks the whole as done,
    if any) is copied after everything else."""
    for root, folders, files in os.walk(source):
        folders.sort()
        here = os.path.join(target, os.path.relpath(root, source))
        if LATEST in files:  # a checkpoint folder
            if weights:
                _copy_checkpoint(root, here)
            elif os.path.isdir(here):  # an earlier export's (of the job then unfinished): it would load as the policy
                shutil.rmtree(here)
            continue
        for name in sorted(files):
            if not name.endswith(PARTIAL_SUFFIX) and not (root == source and name in (last, leave)):
                _copy(os.path.join(root, name), os.path.join(here, name))
    if last is not None:
        _copy(os.path.join(source, last), os.path.join(target, last))


def export_results(out: str, dest: str, unfinished: bool = False, weights: bool = True) -> dict[str, int]:
    """Copy ``out``'s finished jobs, references, built archives and timing into ``dest`` (and, with
    ``unfinished``, the started jobs' run directories to resume from; without ``weights``, the finished
    jobs go without their checkpoints: what the tables read, 7-13 % of the space); returns how many
    finished jobs were copied, how many unfinished ones were copied and how many were left behind."""
    if not os.path.isdir(os.path.join(out, "runs")) and not os.path.isdir(os.path.join(out, "populations")):
        raise ValueError(f"{out}: not a results directory (no runs/ or populations/; expected the --out of a reproduce)")
    if os.path.abspath(out) == os.path.abspath(dest):
        raise ValueError(f"export: {dest} is the results directory itself; expected another directory")
    with directory_lock(dest, "export"):
        return _export_locked(out, dest, unfinished, weights)


def _export_locked(out: str, dest: str, unfinished: bool, weights: bool) -> dict[str, int]:
    copied = resumable = left = 0
    for run_dir in sorted(glob.glob(os.path.join(out, "runs", "*", "*"))):
        target = os.path.join(dest, os.path.relpath(run_dir, out))
        if os.path.isfile(os.path.join(run_dir, EVALUATION)):
            _copy_tree(run_dir, target, last=EVALUATION, weights=weights)
            copied += 1
        elif unfinished and not os.path.isfile(os.path.join(target, EVALUATION)):  # never over a finished copy
            # a job that finishes mid-copy: its evaluation stays behind, as the checkpoint copied may be an earlier one
            _copy_tree(run_dir, target, last=None, leave=EVALUATION)
            resumable += 1
        else:
            left += 1
    populations = os.path.join(out, "populations")
    for path in sorted(glob.glob(os.path.join(populations, "*.json"))):  # the reference robots' evaluations
        _copy(path, os.path.join(dest, "populations", os.path.basename(path)))
    for manifest in sorted(glob.glob(os.path.join(populations, "*", "manifest.json"))):  # archives the run built
        if STAGING_MARK in os.path.basename(os.path.dirname(manifest)):  # an interrupted write's staging folder
            continue
        archive = os.path.dirname(manifest)  # whole once it has its manifest: that goes last
        _copy_tree(archive, os.path.join(dest, os.path.relpath(archive, out)), last="manifest.json")
    if os.path.isfile(os.path.join(out, TIMING_FILE)):  # dest's invocations and out's, each once
        into = os.path.join(dest, TIMING_FILE)
        write_timing(into, merge_invocations(read_invocations(into), read_invocations(os.path.join(out, TIMING_FILE))))
    return {"finished jobs": copied, "unfinished jobs copied": resumable, "unfinished jobs left behind": left}
