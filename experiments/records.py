"""Carry a results directory to another machine: its finished jobs, small enough to commit.

A ``reproduce`` run at the paper's budget outlives a working session, and a session's machine may
not come back (the paper-core run lost 14 finished jobs that way). :func:`export_results` copies
what reading or resuming the run needs into ``dest``: every finished job's run directory (the job's
``evaluation.json`` is there) with only the latest checkpoint of each checkpoint folder (the
trained weights; the older one stays behind), the references' evaluations, the archives the run built (their
``.runs`` build directories stay behind) and ``timing.json``. ``reproduce`` on ``dest``, with
the same preset, reads those jobs instead of running them and runs the rest from nothing; an
unfinished job is not exported, as its checkpoint would only resume on the same kind of machine
anyway. Every file is written whole or not at all (``assistive_marl.files.atomic_path``), so an
export killed half-way leaves ``dest`` readable, and exporting again updates it.
"""

from __future__ import annotations

import glob
import json
import os
import shutil

from assistive_marl.files import PARTIAL_SUFFIX, atomic_path
from experiments.pipeline import EVALUATION
from learners.rl.checkpoint import LATEST

__all__ = ["export_results"]


def _copy(source: str, target: str) -> None:
    os.makedirs(os.path.dirname(target), exist_ok=True)
    with atomic_path(target) as partial:
        shutil.copyfile(source, partial)


def _latest_checkpoint(directory: str) -> list[str]:
    """The files of a checkpoint folder's latest checkpoint, its pointer last (so a copy in that order
    never points at a checkpoint that is not there)."""
    with open(os.path.join(directory, LATEST), encoding="utf-8") as handle:
        name = json.load(handle)["name"]
    return [name + ".safetensors", name + ".json", LATEST]


def _copy_tree(source: str, target: str, last: str) -> None:
    """A finished job's or archive's files, every sub-folder included (RMA keeps its adapter's run in
    one); a folder of checkpoints gives only its latest; a writer's temporary ``.partial`` file is
    never copied; ``last`` (the file that marks the whole as done) is copied after everything else."""
    for root, folders, files in os.walk(source):
        folders.sort()
        here = os.path.join(target, os.path.relpath(root, source))
        if LATEST in files:  # a checkpoint folder
            for name in _latest_checkpoint(root):
                _copy(os.path.join(root, name), os.path.join(here, name))
            continue
        for name in sorted(files):
            if not name.endswith(PARTIAL_SUFFIX) and not (root == source and name == last):
                _copy(os.path.join(root, name), os.path.join(here, name))
    _copy(os.path.join(source, last), os.path.join(target, last))


def export_results(out: str, dest: str) -> dict[str, int]:
    """Copy ``out``'s finished jobs, references, built archives and timing into ``dest``; returns how
    many finished jobs were copied and how many started but unfinished ones were left behind."""
    if not os.path.isdir(os.path.join(out, "runs")) and not os.path.isdir(os.path.join(out, "populations")):
        raise ValueError(f"{out}: not a results directory (no runs/ or populations/; expected the --out of a reproduce)")
    if os.path.abspath(out) == os.path.abspath(dest):
        raise ValueError(f"export: {dest} is the results directory itself; expected another directory")
    copied = left = 0
    for run_dir in sorted(glob.glob(os.path.join(out, "runs", "*", "*"))):
        if not os.path.isfile(os.path.join(run_dir, EVALUATION)):
            left += 1
            continue
        _copy_tree(run_dir, os.path.join(dest, os.path.relpath(run_dir, out)), last=EVALUATION)
        copied += 1
    populations = os.path.join(out, "populations")
    for path in sorted(glob.glob(os.path.join(populations, "*.json"))):  # the reference robots' evaluations
        _copy(path, os.path.join(dest, "populations", os.path.basename(path)))
    for manifest in sorted(glob.glob(os.path.join(populations, "*", "manifest.json"))):  # archives the run built
        archive = os.path.dirname(manifest)  # whole once it has its manifest: that goes last
        _copy_tree(archive, os.path.join(dest, os.path.relpath(archive, out)), last="manifest.json")
    if os.path.isfile(os.path.join(out, "timing.json")):
        _copy(os.path.join(out, "timing.json"), os.path.join(dest, "timing.json"))
    return {"finished jobs": copied, "unfinished jobs left behind": left}
