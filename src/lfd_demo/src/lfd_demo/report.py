"""The demo's report: a picture of a cell (robot and objects) drawn with matplotlib without a
display, joint positions over time, clearance of the arm to the scene, and YAML files of
the task and the trajectories."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402
import yaml  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

OBJECT_COLOURS = {"red_box": (0.85, 0.1, 0.1), "green_box": (0.1, 0.7, 0.2), "blue_box": (0.1, 0.3, 0.9),
                  "yellow_box": (0.95, 0.85, 0.1), "table": (0.6, 0.45, 0.3)}


def shape_mesh(kind, dims):
    """trimesh of a (kind, dims) shape in its own frame (URDF conventions)."""
    if kind == "box":
        return trimesh.creation.box(extents=dims)
    if kind == "cylinder":
        return trimesh.creation.cylinder(radius=dims[0], height=dims[1], sections=24)
    if kind == "sphere":
        return trimesh.creation.icosphere(radius=dims[0], subdivisions=2)
    if kind == "cone":
        return trimesh.creation.cone(radius=dims[0], height=dims[1], sections=24)
    if kind == "mesh":
        return trimesh.Trimesh(np.asarray(dims[0]), np.asarray(dims[1]), process=False)
    return None


def robot_meshes(model, positions):
    """[(trimesh in the root frame, rgb)] of the robot's visual geometry at `positions`."""
    tf = model.link_transforms(positions)
    out = []
    for name, link in model.links.items():
        for shape in link.visuals:
            mesh = shape.load_mesh() if shape.kind == "mesh" else shape_mesh(shape.kind, shape.dims)
            if mesh is None:
                continue
            mesh = mesh.copy()
            mesh.apply_transform(tf[name] @ shape.origin)
            rgb = tuple(shape.rgba[:3]) if shape.rgba else (0.5, 0.5, 0.55)
            out.append((mesh, rgb))
    return out


def object_meshes(objects, skip=("table",)):
    out = []
    for oid, obj in objects.items():
        if oid in skip:
            continue
        for kind, dims, pose in obj.shapes:
            mesh = shape_mesh(kind, dims)
            if mesh is not None:
                mesh.apply_transform(obj.pose @ pose)
                out.append((mesh, OBJECT_COLOURS.get(oid, (0.6, 0.6, 0.6))))
    return out


def render(path, title, meshes, focus=None, elev=25, azim=-60):
    """Shaded triangles of the meshes, seen from (elev, azim), into a PNG."""
    fig = plt.figure(figsize=(7, 6), dpi=110)
    ax = fig.add_subplot(111, projection="3d")
    light = np.array([0.4, -0.3, 0.85])
    light /= np.linalg.norm(light)
    allv = []
    for mesh, rgb in meshes:
        tris = mesh.vertices[mesh.faces]
        shade = 0.45 + 0.55 * np.clip(mesh.face_normals @ light, 0.0, 1.0)
        colours = np.clip(np.outer(shade, rgb), 0.0, 1.0)
        ax.add_collection3d(Poly3DCollection(tris, facecolors=colours, edgecolors="none"))
        allv.append(mesh.vertices)
    allv = np.vstack(allv)
    centre = allv.mean(axis=0) if focus is None else np.asarray(focus)
    half = max(0.25, float(np.max(np.abs(allv - centre))) if focus is None else 0.25)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(max(-0.05, centre[2] - half), centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_joints(path, title, times, positions, names):
    fig, ax = plt.subplots(figsize=(9, 4.5), dpi=110)
    for j, name in enumerate(names):
        if name.startswith("joint_") and "finger" in name:
            continue
        ax.plot(times, positions[:, j], label=name)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("joint position (rad)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def arm_clearance(model, disabled_pairs, objects, names, positions, events, gripper_links, step=5):
    """Smallest distance between the arm's moving links (not the gripper) and the scene objects over
    every `step`-th state (m) and the pair; objects move as the events say: (point index,
    "attach" | "detach", object id, link); a held object is left out while held."""
    from lfd_task_planner.collision import CollisionChecker
    from lfd_task_planner.transforms import invert
    checker = CollisionChecker(model, disabled_pairs)
    ignored = [l for l in checker.collision_links
               if l in gripper_links or model.rigidly_attached(l)[0] == model.root]
    for oid, obj in objects.items():
        checker.set_object(oid, obj.shapes, obj.pose)
        for link in ignored:
            checker.allow(link, oid)
    by_index = {e[0]: e for e in events}
    held = {}
    best, pair = np.inf, None
    for k, q in enumerate(positions):
        state = dict(zip(names, q))
        if k % step == 0 or k in by_index:
            d, p = checker.min_distance(state)
            if d < best:
                best, pair = d, p
        if k in by_index:
            _, kind, oid, link = by_index[k]
            t_link = model.link_transforms(state)[link]
            if kind == "attach":
                held[oid] = invert(t_link) @ checker.object_pose(oid)
                checker.remove_object(oid)
            else:
                checker.set_object(oid, objects[oid].shapes, t_link @ held.pop(oid))
                for link in ignored:
                    checker.allow(link, oid)
    return best, pair


def write_yaml(path, data):
    with open(path, "w") as f:
        yaml.safe_dump(data, f, sort_keys=False, default_flow_style=None)


def trajectory_dict(joint_names, times, positions, velocities=None):
    out = {"joint_names": list(joint_names), "points": []}
    for k, t in enumerate(times):
        p = {"time_from_start": round(float(t), 4), "positions": [round(float(v), 6) for v in positions[k]]}
        if velocities is not None:
            p["velocities"] = [round(float(v), 6) for v in velocities[k]]
        out["points"].append(p)
    return out
