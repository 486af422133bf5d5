"""One module per MTDF keyframe kind, registered by name (`KINDS`), in the roles of MoveIt
Task Constructor's stages: `pick` generates grasps and plans the approach and the lift (a
generator), `trajectory`, `articulate` and `insert` propagate the held object along a path
(propagators: each only says where the object goes, the core follows it with the grasp),
`place` and `release` end the holding. The free motions between them are the core's
connectors (free_motion.py). A new kind is one module here that calls `register`; the
planner's core (episode.py) asks the kind by name and needs no edit.
"""
from dataclasses import dataclass, field

import numpy as np

KINDS = {}


@dataclass
class HeldPath:
    """Where a held kind takes the object: its poses in the planning frame (the first is
    where it starts), a parameter along them (`along`: m of path, or rad of turn) with the
    speed in its unit per s, or the given times; per object axis whether the rotation about
    it is free (the planner may choose it); the position tolerance (m, per object axis)."""
    poses: np.ndarray                 # (n, 4, 4)
    along: np.ndarray                 # (n,) increasing from 0
    speed: float = None               # unit of `along` per second
    times: np.ndarray = None          # (n,) s, or None
    unit: str = "m"                   # of `along` and speed: "m" or "rad"
    free_rotation: np.ndarray = field(default_factory=lambda: np.zeros(3, bool))
    tolerance: np.ndarray = field(default_factory=lambda: np.full(3, 0.001))
    lift_first: bool = True           # the pick lifts the object before (false: it is fixed, e.g. a handle)
    touch: tuple = (0, -1)            # poses where the object may touch what it rests on (its supports there)
    label: object = None              # pose index -> how a message names it (default "pose i")

    def name(self, i):
        return self.label(i) if self.label else f"pose {i}"


@dataclass
class Kind:
    name: str
    role: str                         # "start" (pick), "held" (keeps holding), "end" (place, release)
    object_path: object = None        # held kinds: (keyframe, origin, t_object_now) -> HeldPath


def register(kind):
    if kind.name in KINDS:
        raise ValueError(f"keyframe kind '{kind.name}' is registered twice")
    KINDS[kind.name] = kind
    return kind


def kind(name):
    try:
        return KINDS[name]
    except KeyError:
        raise ValueError(f"keyframe type '{name}' has no planner stage (known: {', '.join(sorted(KINDS))})") \
            from None


from . import articulate, insert, pick, place, release, trajectory  # noqa: E402,F401  (each registers)
