"""What packing scenes into one PyBullet client would save: one more scene's bodies in an existing client.

Builds one scene of each env as usual (its own client), then runs its ``_scene_build`` 16 more times in
that client with the world kept (``configure_world`` skipped, so nothing is reset): the bodies overlap
and nothing is stepped, so this measures memory only, not a packed env. Prints, per env, the resident
memory each extra scene added (MB). Run: ``python tools/pack_probe.py`` (docs/performance.md, Memory).
"""
import gc
import json
import sys

import pybullet as p

import assistive_marl
from assistive_marl import physics
from assistive_marl.bench import rss_mb

def probe(env_id: str, n: int = 16) -> dict:
    env = assistive_marl.make(env_id)   # scene 0: its own client, built as usual
    env.reset(seed=0)
    real = physics.configure_world
    # later builds in the same client: keep the world (no resetSimulation), add the bodies again
    def noop(*args, **kwargs):
        return None

    patched = [m for name, m in list(sys.modules.items()) if name.startswith("assistive_marl") and hasattr(m, "configure_world")]
    for m in patched: m.configure_world = noop
    try:
        gc.collect(); physics.release_freed_memory(); before = rss_mb()
        for _ in range(n):
            env._scene_build()
        after = rss_mb()
    finally:
        for m in patched: m.configure_world = real
    bodies = p.getNumBodies(physicsClientId=env._client)
    env.close()
    return {"env": env_id, "extra_scenes": n, "mb_per_extra_scene": round((after - before) / n, 2), "bodies": bodies}

if __name__ == "__main__":
    for e in ("AssistiveReacher-v1", "ItchScratching-v0", "BedBathing-v0"):
        print(json.dumps(probe(e)))
