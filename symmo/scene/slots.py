"""A scene family's collision structure: a number of obstacle slots per kind, filled per scene.

:func:`scene_collision` builds one :class:`~symmo.constraints.collision.Collision` with
``slots[kind]`` slots of each kind (at least the scene's own counts); the scene's obstacles
fill the first slots of their kind, in scene order, and the rest are switched off
(``active`` 0, parked at a pose no robot reaches). :func:`slot_parameters` gives the values
that put another scene of the family into the same structure: every filled slot's pose and
size, and the flags. Slots are ordered by kind (box, cylinder, sphere, capsule, half-space),
so a scene's obstacle order does not change the structure.
"""

from __future__ import annotations

from symmo.constraints.collision import Collision
from symmo.errors import SpecError
from symmo.scene.scene import KIND_FIELDS, Obstacle, Scene

#: Where an unused slot waits (m): far below any robot's reach.
PARKED = (0.0, 0.0, -1000.0)
#: The placeholder obstacle of each kind that fills an unused slot.
_FILLER = {
    "box": {"size": (0.1, 0.1, 0.1)},
    "cylinder": {"radius": 0.05, "height": 0.1},
    "sphere": {"radius": 0.05},
    "capsule": {"radius": 0.05, "length": 0.1},
    "halfspace": {},
}


def _check_slots(slots, scene: Scene) -> dict[str, int]:
    counts = scene.counts()
    if slots is None:
        return counts
    if not isinstance(slots, dict) or not all(k in KIND_FIELDS for k in slots):
        raise SpecError(f"slots must map obstacle kinds ({', '.join(KIND_FIELDS)}) to counts; got {slots!r}.")
    out = {}
    for kind in KIND_FIELDS:
        n = slots.get(kind, 0)
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise SpecError(f"slots[{kind!r}] must be a whole number >= 0; got {n!r}.")
        if n:
            out[kind] = n
    return out


def _filled(scene: Scene, slots: dict[str, int]) -> tuple[list[Obstacle], list[float]]:
    """The obstacle in every slot (kind-major) and its flag; SpecError where a kind overflows."""
    counts = scene.counts()
    over = {k: n for k, n in counts.items() if n > slots.get(k, 0)}
    if over:
        raise SpecError(
            "the scene has more obstacles than slots: "
            + ", ".join(f"{n} {k}(s) for {slots.get(k, 0)} slot(s)" for k, n in over.items())
            + f"; build the structure with slots of at least {counts}."
        )
    obstacles, flags = [], []
    for kind, n in slots.items():
        present = [o for o in scene.obstacles if o.kind == kind]
        for i in range(n):
            if i < len(present):
                obstacles.append(present[i])
                flags.append(1.0)
            else:
                obstacles.append(Obstacle(f"unused {kind} {i}", kind, PARKED, **_FILLER[kind]))
                flags.append(0.0)
    return obstacles, flags


def scene_collision(robot, scene: Scene, slots=None, margin=0.0, label="scene", **kwargs) -> Collision:
    """One Collision for the scene family: ``slots`` per kind, the scene's obstacles in them.

    Args:
        robot: the robot.
        scene: the obstacles of this instance.
        slots: ``{kind: count}`` (default the scene's own counts); each at least the scene's.
        margin: clearance (m, >= 0), a runtime parameter.
        label: the constraint's label (parameters ``<label>.obstacle<k>.<field>``, ``<label>.active``).
        **kwargs: further :class:`~symmo.constraints.collision.Collision` arguments (``links``,
            ``times``, ``spheres_per_link``, ``swept``, ...).

    Raises:
        SpecError: a bad ``slots``, or more obstacles of a kind than its slots.
    """
    obstacles, flags = _filled(scene, _check_slots(slots, scene))
    return Collision(
        robot, [o.shape() for o in obstacles], margin=margin, label=label, active=flags, **kwargs
    )


def slot_parameters(collision: Collision, scene: Scene) -> dict:
    """Parameter values that put ``scene`` into the slots of ``collision`` (for ``solve(params=)``).

    Raises:
        SpecError: more obstacles of a kind than ``collision`` has slots, or slots whose kinds
            do not match the family's order.
    """
    slots: dict[str, int] = {}
    for shape in collision.obstacles:
        slots[shape.kind] = slots.get(shape.kind, 0) + 1
    unknown = [k for k in scene.counts() if k not in slots]
    if unknown:
        raise SpecError(
            f"{collision.label} has no slot of the kind(s) {unknown}; its slots: {slots}. "
            "Build the family's structure with slots for every kind its scenes hold."
        )
    obstacles, flags = _filled(scene, slots)
    values = {f"{collision.label}.active": flags}
    for k, obstacle in enumerate(obstacles):
        for field, value in obstacle.shape().parameter_items().items():
            values[f"{collision.label}.obstacle{k}.{field}"] = value
    return values
