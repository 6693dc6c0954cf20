"""Several scenes in one PyBullet client: a client costs about 28 MB, a scene's bodies 0.1-5 MB.

A :class:`SharedWorld` is one DIRECT client that holds up to :attr:`SharedWorld.capacity` scenes of
one env id. Every scene is built **at the origin**, as it would be in a client of its own, and kept
from touching the others by collision filter bits: scene ``k`` owns two bits, one for its moving links
and one for its fixed ones, and each link's group and mask are set so that it meets exactly what it
met alone (moving with moving and fixed, fixed with moving only; Bullet's defaults for a single
scene). Bullet solves each simulation island on its own and in the order of its bodies, so a scene
steps to the same bits whether it is alone or one of sixteen (checked bitwise by the tests on every
env; PyBullet's ``batchsim3_grasp.py`` example packs scenes at spatial offsets instead, which would
change the last bits of every position and so every number a run produces).

What packing changes for a caller: one ``stepSimulation`` advances every scene of the client, so a
packed scene is stepped only through its vector (:class:`assistive_marl.vector.VectorEnv`), and
anything the env reads from the world must be asked of its own bodies (a ray test or a body count
would see the other scenes). A packed scene does not render.
"""

from __future__ import annotations

import pybullet as p

from assistive_marl.physics import configure_world

__all__ = ["SharedWorld", "confine_collisions"]

#: Bullet's filter groups are 32-bit ints and a scene takes two bits (moving links, fixed links).
MAX_SCENES_PER_CLIENT = 16


def confine_collisions(client: int, bodies: range, slot: int, disabled: set[tuple[int, int]]) -> None:
    """Give every link of ``bodies`` the filter bits of scene ``slot``: it collides as Bullet's defaults
    would let it (a link with mass as DefaultFilter, a massless one as StaticFilter: moving meets
    everything, fixed meets only moving) but only with links of the same scene. ``disabled`` holds the
    (body, link) pairs the scene took out of collision entirely; they stay out."""
    if not 0 <= slot < MAX_SCENES_PER_CLIENT:
        raise ValueError(f"slot: expected an int in [0, {MAX_SCENES_PER_CLIENT}), got {slot!r}")
    moving, fixed = 1 << (2 * slot), 1 << (2 * slot + 1)
    for body in bodies:
        for link in range(-1, p.getNumJoints(body, physicsClientId=client)):
            if (body, link) in disabled:
                continue
            if p.getDynamicsInfo(body, link, physicsClientId=client)[0] > 0:
                group, mask = moving, moving | fixed
            else:
                group, mask = fixed, moving
            p.setCollisionFilterGroupMask(body, link, _int32(group), _int32(mask), physicsClientId=client)


def _int32(bits: int) -> int:
    """Bits 0-31 as the signed 32-bit int that PyBullet takes (bit 31 set: negative)."""
    return bits - (1 << 32) if bits >= 1 << 31 else bits


class SharedWorld:
    """One DIRECT client that scenes join (``make(env_id, world=shared)``) until it is full.

    The first scene configures the world (gravity, time step, solver); later scenes must ask for the
    same configuration. :meth:`step` advances every scene at once; :meth:`close` ends the client.
    """

    capacity: int

    def __init__(self, capacity: int = MAX_SCENES_PER_CLIENT) -> None:
        if isinstance(capacity, bool) or not isinstance(capacity, int) or not 1 <= capacity <= MAX_SCENES_PER_CLIENT:
            raise ValueError(f"capacity: expected an int in [1, {MAX_SCENES_PER_CLIENT}], got {capacity!r}")
        self.capacity = capacity
        self.client = p.connect(p.DIRECT)
        if self.client < 0:
            raise RuntimeError("could not connect to a PyBullet physics server")
        self.scenes = 0
        self._configuration: dict[str, float] | None = None

    @property
    def full(self) -> bool:
        return self.scenes >= self.capacity

    def claim_slot(self) -> int:
        """The next free slot, for a scene about to be built."""
        if self.client < 0:
            raise RuntimeError("the shared world is closed")
        if self.full:
            raise RuntimeError(f"the shared world holds {self.capacity} scenes already")
        self.scenes += 1
        return self.scenes - 1

    def configure(self, **configuration: float) -> None:
        """``physics.configure_world`` for the first scene; a later scene must ask for the same."""
        if self._configuration is None:
            configure_world(self.client, **configuration)
            self._configuration = dict(configuration)
        elif configuration != self._configuration:
            raise ValueError(f"a scene asked for world {configuration}, but this shared world is {self._configuration}")

    def step(self) -> None:
        p.stepSimulation(physicsClientId=self.client)

    def close(self) -> None:
        if self.client >= 0:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:  # already gone
                pass
            self.client = -1

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown
            pass
