"""The results table: normalized reward, normalized mean return and task metric per (spec, robot,
split), mean +- sample std over seeds, the references beside the learners, and the difference of
every pair of learners' means with their pooled std; written as results.csv / results.md.

Rows follow the evaluations given, not a list of names: a learner from the registry or a plug-in
shows like the built-ins. The Markdown lists learners in the order given (a learner's adapted row,
``<name>+adapt``, right after it), then the references. ``<name>@adapted`` is the policy before
adaptation on the same test members, evaluated the same way (one member at a time: the
evaluation's ``adapted_before``; for older runs without it, the whole-split evaluation's first n
members, where only n were adapted to), so that "+adapt" is compared with it and not with the
whole test split.

Intervals (:mod:`experiments.intervals`, named in one line of every table): each row's normalized
mean return carries its 95 % t interval over the row's runs, ``pooled_low`` / ``pooled_high`` (a run
is a replicate; a row of one run has none); each pair of learners on that measure the difference of
their means with its interval and p-value (``difference_low`` / ``difference_high``, ``p``; Welch's t,
or the paired t where both rows read the same jobs (a policy before and after adapting) or ran on
the same population draws, one per run: ``test``), and the
probability that a run of the better scores above a run of the worse with its interval (``poi``,
``poi_degenerate`` where every resample agreed); and each ``<name>+adapt`` row, against
``<name>@adapted`` on the same humans, the paired difference after - before over runs (``adapt_gain``).
"""

from __future__ import annotations

import csv
import itertools
import logging
import os
import zlib
from typing import Any, Sequence

import numpy as np

from assistive_marl.files import atomic_path, write_atomic, write_json_atomic
from experiments.intervals import METHOD, difference, mean_interval, normalized_mean_return_score, probability_of_improvement
from experiments.timing import PEAK_PREFIX, TIMING_FILE, busy_seconds, timing_totals, write_timing
from experiments.presets import DRAW_MARK, base_spec
from learners.evaluation import PERSON_SPLITS, normalized_mean_return, normalized_rewards
from learners.references import EXPERT, REFERENCES, SCRIPTED, ZERO
from learners.rl.jobs import JobKey

logger = logging.getLogger(__name__)

__all__ = ["ADAPTED_SUFFIX", "CEILING", "DEFAULT_ADAPTER_LABELS", "adapter_labels", "CLEARANCE", "GAIN_SOURCES", "GOAL_BLIND_FLOOR", "headroom", "ONLINE_SAME_SUFFIX", "ONLINE_SUFFIX", "adaptation_gains", "job_machines", "SAME_MEMBERS_SUFFIX", "ordered_robots", "summarize", "write_results", "write_json"]

#: the tables' split names: in distribution, the held-out task range (the paper's OOD), another draw's
#: humans at trained task values (new people), and another draw's humans at held-out values (both)
SPLIT_NAMES = {"train": "IND", "test": "OOD", "person": "OOD-person", "person_test": "OOD-both"}
#: an adapter's rows are ``<learner>+<label>`` (adapted) and ``<learner>@<same_label>`` (the frozen policy on
#: the same people), with the labels its evaluation stores (``adapters``); these are Algorithm 2's and the
#: online offset's, which runs evaluated before adapters were named carry without saying
DEFAULT_ADAPTER_LABELS = {"between": ("adapt", "adapted"), "within": ("online", "online")}
ADAPTED_SUFFIX = "+" + DEFAULT_ADAPTER_LABELS["between"][0]
SAME_MEMBERS_SUFFIX = "@" + DEFAULT_ADAPTER_LABELS["between"][1]  #: the unadapted policy on the members that were adapted to
ONLINE_SUFFIX = "+" + DEFAULT_ADAPTER_LABELS["within"][0]  #: adapting within the episode: the episodes after the first with each person
ONLINE_SAME_SUFFIX = "@" + DEFAULT_ADAPTER_LABELS["within"][1]  #: the unadapted policy on the same consecutive episodes
#: the paired after - before readings: (adapter kind, what it adds to the label, after, before (evaluation
#: keys), split, which returns)
GAIN_SOURCES = (("between", "", "adapted", "adapted_before", "test", "returns"),
                ("within", "", "online_test", "online_test_before", "test", "returns"),
                ("within", ", first episode", "online_test", "online_test_before", "test", "first_returns"),
                ("within", "", "online_train", "online_train_before", "train", "returns"),
                ("within", ", first episode", "online_train", "online_train_before", "train", "first_returns"))


def adapter_labels(evaluation: dict[str, Any]) -> dict[str, tuple[str, str]]:
    """Per adapter kind, the (label, same_label) of an evaluation's adapter rows."""
    stored = evaluation.get("adapters", {})
    return {kind: (stored[kind]["label"], stored[kind]["same_label"]) if kind in stored else default
            for kind, default in DEFAULT_ADAPTER_LABELS.items()}


def write_json(path: str, data: Any) -> None:
    """JSON written whole or not at all (``assistive_marl.files``)."""
    write_json_atomic(path, data)


def _std(values: list[float]) -> float:
    return float(np.std(values, ddof=1)) if len(values) > 1 else 0.0


def _privileged_learner(robot: str) -> bool:
    """Whether ``robot`` names a registered learner that reads the true task at deployment (Learner.privileged)."""
    from learners.api import get_learner, list_learners

    return robot in list_learners() and get_learner(robot).privileged


def summarize(results: dict[JobKey, Any]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Rows per (spec, robot, split) with normalized reward and task metric over seeds; and the
    difference of every pair of learners' means with the pooled std, per spec and split."""
    per_seed: dict[tuple[str, str, str], list[tuple[float, float]]] = {}
    draws: dict[tuple[str, str, str], list[str | None]] = {}  # per row, each run's population draw (None: no draws)
    runs: dict[tuple[str, str, str], list[str]] = {}  # per row, the jobs its runs come from
    metric_names: dict[str, str] = {}
    bounds = set()  # rows of a privileged learner (flagged by its job; named after it for jobs evaluated before the flag)
    for key, value in sorted(results.items()):
        population, robot, seed = key
        if value.get("privileged") or _privileged_learner(robot):
            bounds.add(robot)
        spec = base_spec(population)  # a row gathers a spec's draws: each run normalized by its own draw's references
        labels = adapter_labels(value)
        (adapted, same), (online, online_same) = labels["between"], labels["within"]
        sources = [("train", "train", robot, None), ("test", "test", robot, None), ("test", "adapted", f"{robot}+{adapted}", None)]
        sources += [(split, f"online_{split}{before}", robot + suffix, None) for split in ("train", "test")
                    for before, suffix in (("", f"+{online}"), ("_before", f"@{online_same}"))]
        sources += [(split, source, robot, None) for source, split in PERSON_SPLITS.items()]
        if "adapted_before" in value:  # measured as the adapted ones were: one member at a time
            sources.append(("test", "adapted_before", f"{robot}@{same}", None))
        elif "adapted" in value and len(value["adapted"]["returns"]) < len(value["test"]["returns"]):
            sources.append(("test", "test", f"{robot}@{same}", len(value["adapted"]["returns"])))
        for split, source, label, first in sources:
            if source not in value:
                continue
            against = value["person_draw"] if source in PERSON_SPLITS else population  # whose references normalize it
            zero, expert = results.get(JobKey(against, ZERO)), results.get(JobKey(against, EXPERT))
            if zero is None or expert is None:  # a snapshot taken early
                logger.warning("%s: the zero and expert references of %s are not finished; %s of %s is left out",
                               spec, against, source, "|".join(map(str, key)))
                continue
            learned = np.array(value[source]["returns"][:first])
            n = len(learned)
            floor, top = np.array(zero[split]["returns"][:n]), np.array(expert[split]["returns"][:n])
            score, _ = normalized_rewards(learned, floor, top)
            pooled = normalized_mean_return(learned, floor, top)
            row = (spec, label, SPLIT_NAMES[source if source in PERSON_SPLITS else split])
            per_seed.setdefault(row, []).append((score, float(np.mean(value[source]["metric"][:first])), pooled))
            draws.setdefault(row, []).append(population if DRAW_MARK in population else None)
            runs.setdefault(row, []).append(f"{robot}|{seed}")  # a row's runs: which jobs it reads
            metric_names[spec] = value[source]["metric_name"]
    rows = []
    points: dict[tuple[str, str, str], np.ndarray] = {}  # (spec, robot, split) -> the runs' own scores, for the pairs
    for (spec, robot, shown), values in per_seed.items():
        scores, metrics, pooled = ([v[k] for v in values] for k in range(3))
        points[(spec, robot, shown)] = np.array(pooled)
        estimate = mean_interval(pooled)
        kind = "reference" if robot in REFERENCES else "bound" if robot.split("+")[0].split("@")[0] in bounds else "learner"
        rows.append({"spec": spec, "robot": robot, "kind": kind,
                     "split": shown, "mean": float(np.mean(scores)), "std": _std(scores),
                     "seeds": len(scores), "metric": metric_names[spec], "metric_mean": float(np.mean(metrics)),
                     "metric_std": _std(metrics), "pooled_mean": float(np.mean(pooled)), "pooled_std": _std(pooled),
                     "pooled_low": estimate.low, "pooled_high": estimate.high, "per_seed": [round(s, 4) for s in scores],
                     "pooled_per_seed": [round(s, 4) for s in pooled], "draws": draws[(spec, robot, shown)],
                     "runs": runs[(spec, robot, shown)]})
    differences = []
    learners = [r for r in rows if r["kind"] == "learner"]
    for measure, key in (("normalized reward", ""), ("normalized mean return", "pooled_")):
        for a, b in itertools.permutations(learners, 2):
            if a["spec"] == b["spec"] and a["split"] == b["split"] and (a[key + "mean"], a["robot"]) > (b[key + "mean"], b["robot"]):
                spread = float(np.sqrt((a[key + "std"] ** 2 + b[key + "std"] ** 2) / 2))
                gap = a[key + "mean"] - b[key + "mean"]
                entry = {"spec": a["spec"], "split": a["split"], "measure": measure, "better": a["robot"],
                         "worse": b["robot"], "difference": gap, "pooled_std": spread,
                         "in_pooled_stds": gap / spread if spread > 0 else None}  # None: no spread (one seed each), no ratio
                if key == "pooled_":  # the interval and test of the difference, and P(a run of the better > one of the worse)
                    x, y = points[(a["spec"], a["robot"], a["split"])], points[(b["spec"], b["robot"], b["split"])]
                    if a["runs"] == b["runs"]:  # one policy's rows (before / after adapting): the same jobs, paired
                        paired = True
                    elif same_draws(a["draws"], b["draws"]):  # replicate i of each on population draw i
                        paired, x, y = True, _by_draw(x, a["draws"]), _by_draw(y, b["draws"])
                    else:
                        paired = False
                    test = difference(x, y, paired=paired)
                    poi = probability_of_improvement(x, y, seed=zlib.crc32(f"{a['spec']}|{a['robot']}|{b['robot']}|{a['split']}".encode()))
                    entry.update({"difference_low": test.low, "difference_high": test.high, "p": test.p, "test": test.method,
                                  "poi": poi.estimate, "poi_low": poi.low, "poi_high": poi.high, "poi_degenerate": poi.degenerate})
                differences.append(entry)
    return rows, differences


CEILING = 0.95  #: a split whose best learner reaches this normalized mean return cannot separate learners
GOAL_BLIND_FLOOR = 0.5  #: nor one where the goal-blind scripted robot reaches this
CLEARANCE = 0.10  #: nor one where no learner clears the goal-blind (else the zero) robot by this: nothing learns it


def headroom(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (spec, split): the zero robot's, the goal-blind scripted robot's and the best learner's
    normalized mean return (the expert is 1 by construction), and whether the split can separate
    learners: not where the best learner reaches :data:`CEILING` (no headroom left), the goal-blind
    robot :data:`GOAL_BLIND_FLOOR` (a robot that ignores the person gets half of it), or no learner
    clears the goal-blind robot (the zero robot where there is none) by :data:`CLEARANCE` (the minimum
    detectable difference of the power plan: nothing learns the split). The best learner is taken among
    the rows with the cell's most replicates: a row of fewer (a screen's) is not the split's best."""
    out = []
    for spec, split in sorted({(r["spec"], r["split"]) for r in rows}):
        cell = {r["robot"]: r for r in rows if r["spec"] == spec and r["split"] == split}
        learners = [r for r in cell.values() if r["kind"] == "learner"]
        most = max((r.get("seeds", 1) for r in learners), default=1)
        learners = [r for r in learners if r.get("seeds", 1) == most]
        best = max(learners, key=lambda r: r["pooled_mean"], default=None)
        blind = cell.get(SCRIPTED, {}).get("pooled_mean")
        reasons = []
        if best is not None and best["pooled_mean"] >= CEILING:
            reasons.append(f"the best learner ({best['robot']}) reaches {best['pooled_mean']:.2f} >= {CEILING}")
        if blind is not None and blind >= GOAL_BLIND_FLOOR:
            reasons.append(f"the goal-blind robot reaches {blind:.2f} >= {GOAL_BLIND_FLOOR}")
        floor, floor_name = (blind, "goal-blind") if blind is not None else (cell.get(ZERO, {}).get("pooled_mean", 0.0), "zero")
        if best is not None and best["pooled_mean"] < floor + CLEARANCE:
            reasons.append(f"no learner clears the {floor_name} robot ({floor:.2f}) by {CLEARANCE}: the best scores {best['pooled_mean']:.2f}")
        out.append({"spec": spec, "split": split, "zero": cell.get(ZERO, {}).get("pooled_mean"), "goal_blind": blind,
                    "best": None if best is None else best["robot"], "best_score": None if best is None else best["pooled_mean"],
                    "separates": not reasons, "why_not": "; ".join(reasons)})
    return out


def same_draws(a: Sequence[str | None], b: Sequence[str | None]) -> bool:
    """Whether two rows' runs pair by population draw: each run names its draw, no draw twice in a row,
    and both rows ran on the same draws."""
    return (len(a) > 1 and None not in a and None not in b and len(set(a)) == len(a) == len(b) == len(set(b))
            and set(a) == set(b))


def _by_draw(scores: np.ndarray, draws: Sequence[str]) -> np.ndarray:
    return np.asarray(scores)[np.argsort(np.asarray(draws))]


def adaptation_gains(results: dict[JobKey, Any]) -> list[dict[str, Any]]:
    """Per (spec, learner that adapted, reading of :data:`GAIN_SOURCES`): after - before on the same
    humans (test-time adaptation to OOD humans; within-episode adaptation to both splits' humans, after
    the first episode and in it), in normalized mean return, with its paired
    t interval over runs and its p-value."""
    gains = []
    for key, value in sorted(results.items()):
        spec, robot, _ = key
        zero, expert = results.get(JobKey(spec, ZERO)), results.get(JobKey(spec, EXPERT))
        if robot in REFERENCES or zero is None or expert is None:
            continue
        labels = adapter_labels(value)
        for kind, reading, after, before, split, field in GAIN_SOURCES:
            if before not in value:
                continue
            what = labels[kind][0] + reading
            n = len(value[after][field])
            gains.append(((spec, robot, what, split), {"after": np.array(value[after][field]), "before": np.array(value[before][field]),
                                                       "zero": np.array(zero[split]["returns"][:n]),
                                                       "expert": np.array(expert[split]["returns"][:n])}))
    out = []
    for spec, robot, what, split in sorted({k for k, _ in gains}, key=lambda k: (k[0], k[1], k[3] == "train", k[2])):
        runs = [run for k, run in gains if k == (spec, robot, what, split)]
        test = difference([normalized_mean_return_score(r, "after") for r in runs],
                          [normalized_mean_return_score(r, "before") for r in runs], paired=True)
        out.append({"spec": spec, "robot": robot, "what": what, "split": "IND" if split == "train" else "OOD",
                    "seeds": len(runs), "members": sum(len(r["after"]) for r in runs),
                    "gain": test.estimate, "gain_low": test.low, "gain_high": test.high, "p": test.p})
    return out


def _about(difference: dict[str, Any], focus: str) -> bool:
    """Whether a difference compares ``focus`` (or its adapter rows) with another robot."""
    return any(_base(n) == focus for n in (difference["better"], difference["worse"]))


def _base(robot: str) -> str:
    """The learner a row belongs to: ``palm`` for ``palm``, ``palm+adapt`` and ``palm@adapted``."""
    return robot.split("+", 1)[0].split("@", 1)[0]


def _gap(d: dict[str, Any]) -> str:
    bounds = (f" [{d['difference_low']:.3f}, {d['difference_high']:.3f}]"
              if np.isfinite(d.get("difference_low", float("nan"))) else "")
    return f"{d['difference']:.3f}{bounds}"


def _p(d: dict[str, Any]) -> str:
    return f"{d['p']:.3f} ({d['test']})" if np.isfinite(d.get("p", float("nan"))) else "-"


def _poi(d: dict[str, Any]) -> str:
    if "poi" not in d:
        return "-"
    if d["poi_degenerate"]:
        return f"{d['poi']:.2f} [degenerate]"
    return f"{d['poi']:.2f} [{d['poi_low']:.2f}, {d['poi_high']:.2f}]"


def ordered_robots(names: set[str], learners: Sequence[str] = ()) -> list[str]:
    """Learners in the order given (each followed by its adapter rows: Algorithm 2's, the online offset's,
    any other's), the others by name, then the references."""
    suffixes = (SAME_MEMBERS_SUFFIX, ADAPTED_SUFFIX, ONLINE_SAME_SUFFIX, ONLINE_SUFFIX)

    def place(n: str) -> tuple:
        base, rest = _base(n), n[len(_base(n)):]
        if base not in learners:
            return (len(learners), 0, n)
        return (learners.index(base), -1 if not rest else suffixes.index(rest) if rest in suffixes else len(suffixes), n)

    rest = sorted((n for n in names if n not in REFERENCES), key=place)
    return rest + [r for r in (ZERO, SCRIPTED, EXPERT) if r in names]


def job_machines(results: dict[JobKey, Any]) -> dict[str, int]:
    """How many of the learner jobs in ``results`` each CPU model ran (jobs from before the record are "not recorded")."""
    counts: dict[str, int] = {}
    for key, value in results.items():
        if key.seed is not None and isinstance(value, dict):
            cpu = (value.get("machine") or {}).get("cpu", "not recorded")
            counts[cpu] = counts.get(cpu, 0) + 1
    return counts


def write_results(out: str, rows: list[dict[str, Any]], differences: list[dict[str, Any]], invocations: dict[str, dict[str, Any]],
                  preset_name: str, reports: dict[str, str], workers: int, learners: Sequence[str] = (),
                  latents: dict[str, dict[str, dict[str, Any]]] | None = None,
                  gains: Sequence[dict[str, Any]] = (), machines: dict[str, int] | None = None) -> None:
    """results.csv, results.md, timing.json and differences.json in ``out`` (``invocations``: timing.json's,
    :mod:`experiments.timing`; ``gains``: :func:`adaptation_gains`;
    ``machines``: how many learner jobs each CPU ran, from :func:`job_machines`)."""
    results_csv = os.path.join(out, "results.csv")
    with atomic_path(results_csv) as partial, open(partial, "w", newline="", encoding="utf-8") as handle:
        fields = ["spec", "robot", "kind", "split", "mean", "std", "seeds", "metric", "metric_mean", "metric_std",
                  "pooled_mean", "pooled_std", "pooled_low", "pooled_high", "per_seed", "pooled_per_seed", "draws", "runs"]
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    label = {EXPERT: "oracle (expert)", SCRIPTED: "goal-blind scripted", ZERO: "zero robot"}
    lines = [f"# Results: preset {preset_name}", "",
             "Per population: the normalized reward (mean over members of (R - R_zero) / (R_expert - R_zero)), "
             "the normalized mean return ((mean R - mean R_zero) / (mean R_expert - mean R_zero) over the split's "
             "members: not swayed by members whose expert barely beats the zero robot) and the task's own metric; "
             "mean +- sample std over seeds (references: one deterministic evaluation), and for the normalized mean return "
             "its 95 % interval in brackets (read the conclusions from these). `<learner>+adapt`: after "
             "test-time adaptation to each OOD human; `<learner>@adapted`: the same policy before adaptation on the "
             "same OOD humans, where only the first few were adapted to. `<learner>+online`: adapting within the "
             "episode, the episodes after the first with each person; `<learner>@online`: the same policy without "
             "adapting on the same consecutive episodes.", "", METHOD, ""]
    focus = "palm" if "palm" in learners else (learners[0] if learners else None)
    rooms = headroom(rows)  # per (spec, split): whether the split can separate learners
    for spec in sorted({r["spec"] for r in rows}):
        metric = next(r["metric"] for r in rows if r["spec"] == spec)
        present = [name for name in SPLIT_NAMES.values() if any(r["spec"] == spec and r["split"] == name for r in rows)]
        header = ([f"{split} normalized" for split in present] + [f"{split} norm. mean return" for split in present]
                  + [f"{split} {metric}" for split in present])
        lines += [f"## {spec}", "", "| robot | " + " | ".join(header) + " |", "|---" * (len(header) + 1) + "|"]
        for robot in ordered_robots({r["robot"] for r in rows if r["spec"] == spec}, learners):
            cells = {r["split"]: r for r in rows if r["spec"] == spec and r["robot"] == robot}
            def show(split: str, key: str) -> str:
                r = cells.get(split)
                if r is None:
                    return "-"
                text = f"{r[key + 'mean']:.2f} +- {r[key + 'std']:.2f}" if r["seeds"] > 1 else f"{r[key + 'mean']:.2f}"
                if key == "pooled_" and np.isfinite(r.get("pooled_low", float("nan"))):
                    text += f" [{r['pooled_low']:.2f}, {r['pooled_high']:.2f}]"
                return text
            shown = [show(split, key) for key in ("", "pooled_", "metric_") for split in present]
            lines.append(f"| {label.get(robot, robot)} | " + " | ".join(shown) + " |")
        lines.append("")
        for room in (h for h in rooms if h["spec"] == spec):
            verdict = "can separate learners" if room["separates"] else f"**cannot separate learners**: {room['why_not']}"
            best = "-" if room["best"] is None else f"{room['best']} {room['best_score']:.2f}"
            blind = "-" if room["goal_blind"] is None else f"{room['goal_blind']:.2f}"
            lines.append(f"- Headroom {room['split']}: best learner {best}, goal-blind robot {blind}, expert 1: {verdict}.")
        shown = [d for d in differences if d["spec"] == spec and (focus is None or _about(d, focus))]
        lines += ["", "Differences between learners (better - worse; for the normalized mean return with its 95 % interval, "
                  "the test and its p-value), with the pooled std of the two, sqrt((s_a^2 + s_b^2) / 2), and the probability "
                  "that a run of the better scores above a run of the worse"
                  + (f", of the pairs with {focus} (every pair is in differences.json)" if focus else "") + ":", "",
                  "| measure | split | better | worse | difference | p (test) | pooled std | in pooled stds | P(better > worse) [95 % CI] |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for d in sorted(shown, key=lambda d: (d["measure"], d["split"], -d["difference"])):
            lines.append(f"| {d['measure']} | {d['split']} | {d['better']} | {d['worse']} | {_gap(d)} | {_p(d)} | "
                         f"{d['pooled_std']:.3f} | {'-' if d['in_pooled_stds'] is None else format(d['in_pooled_stds'], '.1f')} | {_poi(d)} |")
        spec_gains = [g for g in gains if g["spec"] == spec]
        if spec_gains:
            lines += ["", "What adaptation did: after - before on the same humans (normalized mean return, paired t "
                      "95 % interval over seeds and its p-value; adapt: Algorithm 2 on OOD humans; online: within the episode, "
                      "the episodes after the first, or the first itself):", "",
                      "| learner | adaptation | split | seeds | humans | after - before [95 % CI] | p |", "|---|---|---|---|---|---|---|"]
            for g in spec_gains:
                bounds = f" [{g['gain_low']:+.3f}, {g['gain_high']:+.3f}]" if np.isfinite(g["gain_low"]) else ""
                p = f"{g['p']:.3f}" if np.isfinite(g["p"]) else "-"
                lines.append(f"| {g['robot']} | {g['what']} | {g['split']} | {g['seeds']} | {g['members']} | "
                             f"{g['gain']:+.3f}{bounds} | {p} |")
        if latents and latents.get(spec):
            lines += ["", "How well each latent carries the task (decoding R^2 of the task vector from the latent, "
                      "ridge fit on train members, scored on test members; first seed; figure in the run's latents.png):", "",
                      "| learner | test decoding R^2 | train fit R^2 |", "|---|---|---|"]
            for name, report in latents[spec].items():
                lines.append(f"| {name} | {report['decoding_r2_test']:.2f} | {report['decoding_r2_train']:.2f} |")
        if spec in reports:
            lines += ["", "The population's build report:", "", reports[spec].split("\n", 2)[-1].strip()]
        lines.append("")
    timing = timing_totals(invocations)
    times = {k: v for k, v in timing.items() if not k.startswith(PEAK_PREFIX)}
    peaks = {k: v for k, v in timing.items() if k.startswith(PEAK_PREFIX)}
    busy = busy_seconds(invocations)
    at_once = (f" Some ran at once: at least one was running for {busy / 60:.1f} min of wall clock."
               if busy is not None and busy < sum(times.values()) - 1.0 else "")
    counts = sorted({int(e["workers"]) for e in invocations.values() if "workers" in e}) or [workers]
    many = "the invocation" if len(invocations) == 1 else f"the {len(invocations)} invocations"
    lines += [f"Wall time, summed over {many} that worked on this directory: {sum(times.values()) / 60:.1f} min "
              f"with {' or '.join(map(str, counts))} worker{'s' if counts != [1] else ''} ({', '.join(f'{k} {v / 60:.1f} min' for k, v in times.items())})." + at_once
              + "".join(f" {k}: {v:.0f}." for k, v in peaks.items()), ""]
    if machines:  # figures are bit-identical only on one kind of machine: say which ran what
        lines += ["Learner jobs by the CPU that trained and evaluated them: "
                  + "; ".join(f"{cpu}: {count}" for cpu, count in sorted(machines.items())) + ".", ""]
    write_atomic(os.path.join(out, "results.md"), "\n".join(lines))
    write_timing(os.path.join(out, TIMING_FILE), invocations)
    write_json(os.path.join(out, "differences.json"), differences)
    write_json(os.path.join(out, "headroom.json"), rooms)
    if gains:
        write_json(os.path.join(out, "adaptation_gains.json"), list(gains))
