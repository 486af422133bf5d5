"""Independent check of a planned trajectory before anyone gets it: timing, joint limits,
velocity limits, a dense collision replay (attach and detach events applied; no link moves
more than 5 mm between checks) and where each placed object really ends up."""
import numpy as np

from .transforms import invert, rotation_angle_between

CONTACT_STAGES = ("close", "release")


def link_radii(model, links):
    """Radius around each link frame that bounds its collision geometry (for motion bounds)."""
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
        problems.append(f"time_from_start not strictly increasing at point {k + 1}")
    lo, hi = model.limits(names)
    bad = np.argwhere((q < lo - 1e-9) | (q > hi + 1e-9))
    if len(bad):
        k, j = bad[0]
        problems.append(f"point {k}: joint '{names[j]}' = {q[k, j]:.6f} outside [{lo[j]}, {hi[j]}]")
    vmax = np.asarray(velocity_limits)
    over = np.argwhere(np.abs(qd) > vmax * (1 + 1e-6) + 1e-9)
    if len(over):
        k, j = over[0]
        problems.append(f"point {k}: joint '{names[j]}' velocity {qd[k, j]:.4f} exceeds {vmax[j]:.4f}")
    dt = np.diff(t)
    if np.all(dt > 0):
        mean_v = np.abs(np.diff(q, axis=0)) / dt[:, None]
        over = np.argwhere(mean_v > vmax * 1.01 + 1e-9)
        if len(over):
            k, j = over[0]
            problems.append(f"points {k}-{k + 1}: joint '{names[j]}' moves at {mean_v[k, j]:.4f} "
                            f"between points, limit {vmax[j]:.4f}")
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


def _replay(traj, events, model, world, places, gripper_links, max_motion, support_distance,
            place_tolerance):
    problems = []
    names = traj.joint_names
    links = [l for l in model.links if model.links[l].collisions]
    radii = link_radii(model, links)
    for link in {e[3] for e in events}:      # links that carry objects take part too
        if link not in radii:
            links.append(link)
            radii[link] = 0.0
    tf = model.link_transforms_batch(names, traj.positions)
    stage = _stage_of(traj)
    by_index = {}
    for e in events:
        by_index.setdefault(e[0], []).append(e)
    held = {}                    # object id -> (link, link_to_object, reach from the link origin)
    pick_support = set()
    detaches = sorted(places)
    for k in range(len(traj.times)):
        state = dict(zip(names, traj.positions[k]))
        if k > 0:
            # sub-steps so that no point of any link (or held object) moves more than max_motion
            worst = 0.0
            for link in links:
                a, b = tf[link][k - 1], tf[link][k]
                r = max([radii[link]] + [h[2] for h in held.values() if h[0] == link])
                move = np.linalg.norm(b[:3, 3] - a[:3, 3]) + r * rotation_angle_between(a[:3, :3], b[:3, :3])
                worst = max(worst, move)
            n = max(1, int(np.ceil(worst / max_motion)))
            allowed = set()
            if stage[k] == "lift":
                allowed |= pick_support
            elif stage[k] in ("place", "release"):
                nxt = next((d for d in detaches if d >= k), None)
                if nxt is not None:
                    obj_id, t_target = places[nxt]
                    allowed |= {(obj_id, o) for o in world.objects_near(obj_id, t_target, support_distance)}
            if stage[k] in CONTACT_STAGES:
                allowed |= {(o, l) for o in world.object_ids() for l in gripper_links}
            for s in range(1, n + 1):
                qs = traj.positions[k - 1] + (traj.positions[k] - traj.positions[k - 1]) * (s / n)
                pairs = world.contacts(dict(zip(names, qs)), allowed=allowed)
                if pairs:
                    problems.append(f"collision between point {k - 1} and {k} (stage "
                                    f"'{stage[k]}'): {', '.join(' - '.join(p) for p in pairs)}")
                    return problems
        for _, kind, obj, link in by_index.get(k, []):
            t_link = tf[link][k]
            if kind == "detach" and obj not in held:
                problems.append(f"point {k}: releases '{obj}', which is not held")
                continue
            if kind == "attach":
                t_obj = world.object_pose(obj)
                to_obj = invert(t_link) @ t_obj
                held[obj] = (link, to_obj, float(np.linalg.norm(to_obj[:3, 3])) + world.bounding_radius(obj))
                pick_support = {(obj, o) for o in world.objects_near(obj, t_obj, support_distance)}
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
                        problems.append(f"point {k}: released '{obj}' but the task places '{tid}' here")
                    elif dp > place_tolerance[0] or dr > place_tolerance[1]:
                        problems.append(f"'{obj}' ends {dp * 1000:.2f} mm / {dr:.4f} rad from its place pose")
    for obj in held:
        problems.append(f"'{obj}' is still held at the end of the trajectory")
    missing = set(places) - {e[0] for e in events if e[1] == "detach"}
    if missing:
        problems.append(f"no release at points {sorted(missing)}")
    return problems
