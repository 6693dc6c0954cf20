"""A released env id's behaviour, as a fingerprint: what ``tests/test_frozen_envs.py`` compares.

    python tests/frozen_envs.py            # print the fingerprints of the registered ids
    python tests/frozen_envs.py --write    # (re)write tests/data/env_fingerprints.json

A fingerprint is one seeded episode of the ParallelEnv with seeded uniform random actions: both
agents' observations at a few steps, the summed rewards and the episode's length. It is compared
within 1e-6, not as a hash of the bytes, so that a last-bit difference of another CPU's libm does not
read as a changed env, while any change of the dynamics, the observations or the reward does.
Rewriting the file is for a new id only: a released id's entry must never change.
"""

from __future__ import annotations

import json
import os
import sys

import numpy as np

PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "env_fingerprints.json")
STEPS_KEPT = (0, 1, 10, 50)


def fingerprint(env_id: str, seed: int = 0) -> dict:
    import assistive_marl

    env = assistive_marl.make(env_id)
    rng = np.random.default_rng(seed)
    observations, _ = env.reset(seed=seed)
    kept = {}
    totals = {agent: 0.0 for agent in env.possible_agents}
    t = 0
    while env.agents:
        if t in STEPS_KEPT:
            kept[str(t)] = {a: np.asarray(o, dtype=np.float64).round(9).tolist() for a, o in observations.items()}
        actions = {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents}
        observations, rewards, _, _, _ = env.step(actions)
        for agent, reward in rewards.items():
            totals[agent] += float(reward)
        t += 1
    env.close()
    return {"observations": kept, "returns": totals, "steps": t}


def main() -> int:
    import assistive_marl

    found = {env_id: fingerprint(env_id) for env_id in sorted(assistive_marl.list_envs())}
    if "--write" in sys.argv:
        with open(PATH, "w", encoding="utf-8") as handle:
            json.dump(found, handle, indent=1)
    else:
        json.dump({k: {"returns": v["returns"], "steps": v["steps"]} for k, v in found.items()}, sys.stdout, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
