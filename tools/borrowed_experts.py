"""Judge an OOD-person split before its learners: each draw's experts with the next draw's people.

``python tools/borrowed_experts.py itch-d2 3 OUT.json [--next]`` plays, for draws i = 0 .. n - 1 of the
spec (draw 0 the zoo's archive of it, the others the zoo's ``SPEC@i``), draw i's co-optimized experts
(which observe the task) with the humans of every other draw j (with ``--next``, of draw i + 1 mod n
only: what a preset with draws meets as OOD-person), matched member by member on their condition, and
prints each pair's normalized mean return on both splits (draw j's zero robot and own experts
normalize it: 1 is as good as their own). Writes the figures to OUT.json (docs/new-people.md).
``--populations DIR`` reads draws 1 .. n - 1 from ``DIR/SPEC@i`` instead of the zoo (the protocol's
reacher-far and bathing draws: ``records/protocol/populations``).
"""

from __future__ import annotations

import argparse
import itertools
import os
import time


def main(spec: str, draws: int, out: str, next_only: bool = False, directory: str | None = None) -> None:
    from assistive_marl.files import write_json_atomic
    from learners.mixed_draws import borrowed_expert_scores
    from populations.archive import Population
    from populations.zoo import zoo_path

    def path(i: int) -> str:
        if i == 0:
            return zoo_path(spec)
        return os.path.join(directory, f"{spec}@{i}") if directory else zoo_path(f"{spec}@{i}")

    populations = {i: Population.load(path(i)) for i in range(draws)}
    started, figures = time.perf_counter(), {}
    pairs = [(i, (i + 1) % draws) for i in range(draws)] if next_only else list(itertools.permutations(range(draws), 2))
    for own, people in pairs:
        figures[f"{own}->{people}"] = borrowed_expert_scores(populations[people], populations[own])
        print(f"draw {own}'s experts, draw {people}'s people: " +
              ", ".join(f"{split} {value:+.3f}" for split, value in figures[f"{own}->{people}"].items()), flush=True)
    record = {"spec": spec, "draws": draws, "episodes": 2, "seed": 0, "seconds": round(time.perf_counter() - started, 1),
              "normalized_mean_return": figures}
    write_json_atomic(out, record)  # a killed run leaves no half-written figures


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="each draw's experts with another draw's people (normalized mean return)")
    parser.add_argument("spec", help="a spec whose draws the zoo ships, e.g. itch-d2")
    parser.add_argument("draws", type=int, help="draws 0 .. DRAWS - 1")
    parser.add_argument("out", help="where the figures go (JSON)")
    parser.add_argument("--next", action="store_true", help="only the pairs i -> i + 1 mod DRAWS (the OOD-person pairs)")
    parser.add_argument("--populations", default=None, metavar="DIR", help="read draws 1 .. DRAWS - 1 from DIR/SPEC@i, not the zoo")
    args = parser.parse_args()
    main(args.spec, args.draws, args.out, args.next, args.populations)
