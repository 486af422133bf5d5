"""Independent check of a planned trajectory before anyone gets it: timing, joint limits,
velocity limits, a dense collision replay (attach and detach events applied; no link moves
more than 5 mm between checks) and where each placed object really ends up."""
import weakref

import numpy as np

from ..transforms import invert, rotation_angle_between

CONTACT_STAGES = ("close", "release")
HELD_STAGES = ("trajectory", "articulate", "insert")    # the held object may touch what it moves along


class Finding(str):
    """A problem's text, with the trajectory point it concerns (None for the whole), so
    that the planner can name the keyframe."""

    def __new__(cls, text, point=None):
        obj = super().__new__(cls, text)
        obj.point = None if point is None else int(point)
        return obj


_RADII = weakref.WeakKeyDictionary()      # model -> {link: radius} (meshes are loaded once)


def link_radii(model, links):
    """Radius around each link frame that bounds its collision geometry (for motion bounds)."""
    cached = _RADII.setdefault(model, {})
    missing = [link for link in links if link not in cached]
    if missing:
        cached.update(_link_radii(model, missing))
    return {link: cached[link] for link in links}


def _link_radii(model, links):
    out = {}
    for link in links:
        r = 0.0
        for s in model.links[link].collisions:
            if s.kind == "box":
                ext = 0.5 * float(np.linalg.norm(s.dims))
            elif s.kind == "cylinder":
                ext = float(np.hypot(s.dims[0], s.dims[1] / 2.0))
            elif s.kind == "sphere":
                ext = float(s.dims[0])
            else:
                ext = float(np.linalg.norm(s.load_mesh().bounds, axis=1).max())
            r = max(r, float(np.linalg.norm(s.origin[:3, 3])) + ext)
        out[link] = r
    return out


def verify(traj, events, model, world, places, velocity_limits, gripper_links,
           max_motion=0.005, support_distance=0.002, place_tolerance=(1e-3, 0.01)):
    """Problems found (empty when the trajectory is fit to run). `world` is a fresh
    collision world holding the scene's objects at their start poses; `places` maps a
    point index of a detach event to (object id, target pose)."""
    problems = []
    t, q, qd = traj.times, traj.positions, traj.velocities
    names = traj.joint_names
    if len(t) < 2:
        return ["trajectory has fewer than two points"]
    if not np.all(np.isfinite(q)) or not np.all(np.isfinite(qd)) or not np.all(np.isfinite(t)):
        problems.append("NaN or infinite values in the trajectory")
        return problems
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        problems.append(Finding(f"time_from_start not strictly increasing at point {k + 1}", k + 1))
    lo, hi = model.limits(names)
    bad = np.argwhere((q < lo - 1e-9) | (q > hi + 1e-9))
    if len(bad):
        k, j = bad[0]
        problems.append(Finding(f"point {k}: joint '{names[j]}' = {q[k, j]:.6f} outside [{lo[j]}, {hi[j]}]", k))
    vmax = np.asarray(velocity_limits)
    over = np.argwhere(np.abs(qd) > vmax * (1 + 1e-6) + 1e-9)
    if len(over):
        k, j = over[0]
        problems.append(Finding(f"point {k}: joint '{names[j]}' velocity {qd[k, j]:.4f} exceeds {vmax[j]:.4f}", k))
    dt = np.diff(t)
    if np.all(dt > 0):
        mean_v = np.abs(np.diff(q, axis=0)) / dt[:, None]
        over = np.argwhere(mean_v > vmax * 1.01 + 1e-9)
        if len(over):
            k, j = over[0]
            problems.append(Finding(f"points {k}-{k + 1}: joint '{names[j]}' moves at {mean_v[k, j]:.4f} "
                                    f"between points, limit {vmax[j]:.4f}", k + 1))
    if problems:
        return problems
    problems.extend(_replay(traj, events, model, world, places, gripper_links, max_motion,
                            support_distance, place_tolerance))
    return problems


def _stage_of(traj):
    stage = [""] * len(traj.times)
    for seg in traj.segments:
        for k in range(seg.first_point, seg.last_point + 1):
            stage[k] = seg.stage
    return stage


def _segment_of(traj):
    """Per point, (first, last) point of its segment."""
    out = [(0, 0)] * len(traj.times)
    for seg in traj.segments:
        for k in range(seg.first_point, seg.last_point + 1):
            out[k] = (seg.first_point, seg.last_point)
    return out


def _motion_arrays(tf, links):
    """Per link: how far its origin moves and how much it turns between consecutive points."""
    out = {}
    for link in links:
        t = tf[link]
        trans = np.linalg.norm(np.diff(t[:, :3, 3], axis=0), axis=1)
        rel = np.einsum("kji,kjl->kil", t[:-1, :3, :3], t[1:, :3, :3])
        cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
        out[link] = (trans, np.arccos(cos))
    return out


class _Batch:
    """Interpolated configurations waiting to be checked together under one allowed set."""

    def __init__(self, world, names):
        self.world, self.names = world, names
        self.allowed, self.configs, self.points = frozenset(), [], []

    def add(self, k, qs, allowed):
        if allowed is not self.allowed and allowed != self.allowed:
            problem = self.check()
            if problem:
                return problem
            self.allowed = allowed
        self.configs.append(qs)
        self.points.extend([k] * len(qs))
        return None

    def check(self, stage_of=None):
        if not self.configs:
            return None
        q = np.vstack(self.configs)
        hits = self.world.in_collision_batch(q, self.names, allowed=self.allowed)
        points, self.configs, self.points = self.points, [], []
        if not hits.any():
            return None
        i = int(np.argmax(hits))
        pairs = self.world.contacts(dict(zip(self.names, q[i])), allowed=self.allowed)
        k = points[i]
        return k, pairs


def _replay(traj, events, model, world, places, gripper_links, max_motion, support_distance,
            place_tolerance):
    problems = []
    names = traj.joint_names
    links = [l for l in model.links if model.links[l].collisions]
    radii = link_radii(model, links)
    carriers = {e[3] for e in events}
    tf = model.link_transforms_batch(names, traj.positions)
    motion = _motion_arrays(tf, set(links) | carriers)
    base = np.max([motion[l][0] + radii[l] * motion[l][1] for l in links], axis=0) if links else \
        np.zeros(len(traj.times) - 1)
    stage = _stage_of(traj)
    segment = _segment_of(traj)
    kind_of = [s.removeprefix("regrasp_") for s in stage]     # a regrasp's stages act as their kind
    by_index = {}
    for e in events:
        by_index.setdefault(e[0], []).append(e)
    held = {}                    # object id -> (link, link_to_object, reach from the link origin)
    pick_support = frozenset()
    detaches = sorted(places)
    place_support = {}
    batch = _Batch(world, names)
    allowed_sets = {}                # (stage kind, next detach) -> allowed pairs, until an event

    def report(found):
        k, pairs = found
        problems.append(Finding(f"collision between point {k - 1} and {k} (stage '{stage[k]}'): "
                                f"{', '.join(' - '.join(p) for p in pairs)}", k))
        return problems

    for k in range(1, len(traj.times)):
        # sub-steps so that no point of any link (or held object) moves more than max_motion
        worst = base[k - 1]
        for link, _, reach in held.values():
            trans, ang = motion[link]
            worst = max(worst, trans[k - 1] + reach * ang[k - 1])
        n = max(1, int(np.ceil(worst / max_motion)))
        kind = kind_of[k]
        nxt = next((d for d in detaches if d >= k), None) if kind in ("place", "release") else None
        key = (kind, nxt, segment[k] if kind in HELD_STAGES else None)
        if key not in allowed_sets:          # the same for every point until the world changes
            allowed = set()
            if kind == "lift":
                allowed |= pick_support
            elif kind in HELD_STAGES:        # what the held object touches along its path
                first, last = segment[k]
                for obj, (link, to_obj, _) in held.items():
                    for i in sorted(set(range(first - 1, last + 1, 3)) | {last}):
                        allowed |= {(obj, o) for o in world.objects_near(obj, tf[link][i] @ to_obj,
                                                                         support_distance)}
            elif nxt is not None:
                if nxt not in place_support:
                    obj_id, t_target = places[nxt]
                    place_support[nxt] = {(obj_id, o) for o in world.objects_near(obj_id, t_target,
                                                                                  support_distance)}
                allowed |= place_support[nxt]
            if kind in CONTACT_STAGES:
                allowed |= {(o, l) for o in world.object_ids() for l in gripper_links}
            allowed_sets[key] = frozenset(allowed)
        steps = np.arange(1, n + 1)[:, None] / n
        qs = traj.positions[k - 1] + (traj.positions[k] - traj.positions[k - 1]) * steps
        found = batch.add(k, qs, allowed_sets[key])
        if found:
            return report(found)
        if k not in by_index:
            continue
        found = batch.check()            # the world changes here: check what came before
        if found:
            return report(found)
        allowed_sets.clear()
        for _, kind, obj, link in by_index[k]:
            t_link = tf[link][k]
            if kind == "detach" and obj not in held:
                problems.append(Finding(f"point {k}: releases '{obj}', which is not held", k))
                continue
            if kind == "attach":
                t_obj = world.object_pose(obj)
                to_obj = invert(t_link) @ t_obj
                held[obj] = (link, to_obj, float(np.linalg.norm(to_obj[:3, 3])) + world.bounding_radius(obj))
                pick_support = frozenset((obj, o) for o in world.objects_near(obj, t_obj, support_distance))
                world.attach(obj, link, held[obj][1], touch_links=gripper_links)
            else:
                _, to_obj, _ = held.pop(obj)
                t_obj = t_link @ to_obj
                world.detach(obj, t_obj)
                target = places.get(k)
                if target is not None:
                    tid, t_target = target
                    dp = float(np.linalg.norm(t_obj[:3, 3] - t_target[:3, 3]))
                    dr = rotation_angle_between(t_obj[:3, :3], t_target[:3, :3])
                    if tid != obj:
                        problems.append(Finding(f"point {k}: released '{obj}' but the task places '{tid}' here", k))
                    elif dp > place_tolerance[0] or dr > place_tolerance[1]:
                        problems.append(Finding(f"'{obj}' ends {dp * 1000:.2f} mm / {dr:.4f} rad from its place pose", k))
    found = batch.check()
    if found:
        return report(found)
    for obj in held:
        problems.append(Finding(f"'{obj}' is still held at the end of the trajectory", len(traj.times) - 1))
    missing = set(places) - {e[0] for e in events if e[1] == "detach"}
    if missing:
        problems.append(Finding(f"no release at points {sorted(missing)}", min(missing)))
    return problems
