"""Path keyframes exported as linear moves (issue 25, item 6), checked by reading them back.

A marker drawing a 10 cm square on the table at 50 mm/s (a trajectory keyframe), a valve
lever turned 90 degrees (articulate, then release) and a peg set into a hole (trajectory,
insert, release) are planned on both cells and written in all four formats. The programs
are read back by tests/export_readers.py (written apart from the exporter): the path stages
are linear moves (MoveL, MOVL, LIN, L) whose TCP targets lie on the planned path (the
marker's on the square within 1 mm) at the path's speed, in the planned configuration, and
the program, replayed as a controller moves it (joint lines between joint targets, straight
TCP lines solved by IK from where the arm stands between linear targets, every blended
corner's region), passes the planner's verification. A pick-and-place-only plan exports
exactly as the exporter did before linear moves existed.
"""
import importlib.util
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace as NS

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

import export_readers as readers
from lfd_demo import usecase
from lfd_task_planner import mtdf
from lfd_task_planner.export import load_plan, reduce, write_program
from lfd_task_planner.export.plan_input import cell_from_planner
from lfd_task_planner.task import PlannerConfig, WorldObject
from lfd_task_planner.task.trajectory import Segment, Trajectory
from test_export_program import (FORMATS, SUFFIX, TASK_TEXT, TEST_PULSES, gripper_actions, parse, resolution,
                                 settings)

REPO = Path(__file__).resolve().parents[1]
GRIP = ("open", "close", "release")
PATHS = ("trajectory", "articulate", "insert")
SQUARE_X0, SQUARE_Z = 0.55, 0.059           # object centre on the table (task origin 1 mm below the world's)
SQUARE = [(SQUARE_X0, -0.05), (SQUARE_X0 + 0.1, -0.05), (SQUARE_X0 + 0.1, 0.05), (SQUARE_X0, 0.05),
          (SQUARE_X0, -0.05)]


# ---------------------------------------------------------------------------- the examples
def _scene():
    objects, _ = usecase.workcell()
    origin = np.eye(4)
    origin[2, 3] = -0.001
    return {"table": objects["table"]}, origin


def _box(oid, xyz, size, kind, colour):
    pose = np.eye(4)
    pose[:3, 3] = xyz
    return WorldObject(oid, pose, [("box", size, np.eye(4))], kind, colour)


def marker():
    objects, origin = _scene()
    objects["marker"] = _box("marker", [0.40, 0.30, 0.059], (0.034, 0.034, 0.12), "marker", "black")
    kfs = [NS(index=0, type="pick", object="marker", line=0),
           NS(index=1, type="trajectory", object="marker", poses=np.array([[x, y, 0.06, 0, 0, 0, 1] for x, y in SQUARE]),
              speed=0.05, times=None, tolerance_position=np.full(3, 0.001),
              tolerance_rotation=np.array([0.01, 0.01, np.inf]), line=0),
           NS(index=2, type="place", object="marker", position=np.array([0.40, 0.30, 0.06]),
              orientation=np.array([0, 0, 0, 1.0]), line=0)]
    return objects, origin, NS(keyframes=kfs, object_descriptors=["marker"], rules={})


def valve():
    objects, origin = _scene()
    cx, cy = 0.60, 0.15
    objects["valve_body"] = _box("valve_body", [cx, cy, 0.029], (0.08, 0.08, 0.06), "valve", "gray")
    objects["valve_lever"] = _box("valve_lever", [cx + 0.04, cy, 0.069], (0.10, 0.036, 0.02), "lever", "red")
    kfs = [NS(index=0, type="pick", object="valve_lever", line=0),
           NS(index=1, type="articulate", object="valve_lever", axis_point=np.array([cx, cy, 0.06]),
              axis_direction=np.array([0, 0, 1.0]), angle=np.pi / 2, speed=0.5, line=0),
           NS(index=2, type="release", object="valve_lever", line=0)]
    return objects, origin, NS(keyframes=kfs, object_descriptors=["valve_lever"], rules={})


def peg():
    objects, origin = _scene()
    objects["peg"] = _box("peg", [0.40, 0.30, 0.039], (0.034, 0.034, 0.08), "peg", "yellow")
    hx, hy, gap, wall, hgt = 0.60, -0.15, 0.040, 0.03, 0.04
    for i, (dx, dy, sx, sy) in enumerate([(gap / 2 + wall / 2, 0, wall, gap + 2 * wall),
                                          (-(gap / 2 + wall / 2), 0, wall, gap + 2 * wall),
                                          (0, gap / 2 + wall / 2, gap, wall), (0, -(gap / 2 + wall / 2), gap, wall)]):
        objects[f"block_{i}"] = _box(f"block_{i}", [hx + dx, hy + dy, hgt / 2 - 0.001], (sx, sy, hgt), "block", "gray")
    top = 0.04 + hgt + 0.01                   # the peg's centre with its bottom 1 cm above the blocks
    kfs = [NS(index=0, type="pick", object="peg", line=0),
           NS(index=1, type="trajectory", object="peg",
              poses=np.array([[hx, hy, top + 0.03, 0, 0, 0, 1], [hx, hy, top, 0, 0, 0, 1]]), speed=0.1, times=None,
              tolerance_position=np.full(3, 0.001), tolerance_rotation=np.array([0.01, 0.01, np.inf]), line=0),
           NS(index=2, type="insert", object="peg", direction=np.array([0, 0, -1.0]), depth=0.04, speed=0.01, line=0),
           NS(index=3, type="release", object="peg", line=0)]
    return objects, origin, NS(keyframes=kfs, object_descriptors=["peg"], rules={})


EXAMPLES = {"marker": marker, "valve": valve, "peg": peg}


def _held_poses(planner, traj, objects):
    """(object, pose) where the plan leaves each object it lets go of, in release order,
    replayed on the plan: the object keeps its pose in the hand from the close on."""
    tf = planner.model.link_transforms_batch(traj.joint_names, traj.positions)[planner.attach_link]
    held, out = {}, []
    for s in traj.segments:
        kind = s.stage.removeprefix("regrasp_")
        if kind == "close":
            held[s.object_id] = np.linalg.inv(tf[s.last_point]) @ objects[s.object_id].pose
        elif kind == "release":
            out.append((s.object_id, tf[s.last_point] @ held.pop(s.object_id)))
    return out


@pytest.fixture(scope="module", params=[(e, c) for e in EXAMPLES for c in usecase.CELLS],
                ids=[f"{e}-{c}" for e in EXAMPLES for c in usecase.CELLS])
def exported(request, tmp_path_factory):
    example, cell = request.param
    planner = usecase.planner(cell, PlannerConfig())
    objects, origin, task = EXAMPLES[example]()
    result = planner.plan(task, objects, origin, {}, budget=20.0)
    assert result.code == 1, result.message
    raw = settings(cell)
    if "pulses_per_degree" not in raw.get("inform", {}):
        raw.setdefault("inform", {})["pulses_per_degree"] = TEST_PULSES
    ecell = cell_from_planner(planner, cell, raw)
    red = reduce(load_plan(result), ecell, objects)
    out = tmp_path_factory.mktemp(f"paths_{example}_{cell}")
    files = {fmt: write_program(red, ecell, fmt, out / f"{cell}{SUFFIX[fmt]}") for fmt in FORMATS}
    return dict(example=example, cell=cell, planner=planner, objects=objects, origin=origin, task=task,
                result=result, reduction=red, files=files, raw=raw, out=out,
                targets=_held_poses(planner, result.trajectory, objects))


# ------------------------------------------------------------------------------ helpers
def _cols(ex):
    traj = ex["result"].trajectory
    return [traj.joint_names.index(j) for j in ex["planner"].arm_joints]


def _fk_tcp(ex, q_full):
    """TCP poses (N, 4, 4) in the world of full joint vectors."""
    planner, traj = ex["planner"], ex["result"].trajectory
    return planner.model.link_transforms_batch(traj.joint_names, np.atleast_2d(q_full))[planner.tcp]


def _base(ex):
    """The robot's base frame in the world: the cell's `base` link (the controller's base frame)."""
    return ex["planner"].model.link_transforms({})["base"]


def _world(ex, target):
    return _base(ex) @ np.array(target.pose, float)


def _planned_tcp(ex):
    return _fk_tcp(ex, ex["result"].trajectory.positions)


def _to_polyline(points, poly):
    """Distance of each point to the polyline `poly`."""
    a, b = poly[:-1], poly[1:]
    ab = b - a
    den = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    rel = points[:, None, :] - a[None]
    s = np.clip(np.einsum("kij,ij->ki", rel, ab) / den, 0, 1)
    return np.linalg.norm(points[:, None, :] - (a[None] + s[..., None] * ab[None]), axis=2).min(axis=1)


def match(ex, prog, fmt):
    """Planned point of each target, in order: a joint target is a planned configuration
    (within the format's rounding), a linear target a planned TCP pose (within 0.1 mm)."""
    traj = ex["result"].trajectory
    q = traj.positions[:, _cols(ex)]
    tcp = _planned_tcp(ex)
    points, k = [], 0
    for i, t in enumerate(prog.targets):
        if t.linear:
            err = np.linalg.norm(tcp[k:, :3, 3] - _world(ex, t)[:3, 3], axis=1)
            tol = 1e-4
        else:
            err = np.abs(q[k:] - np.asarray(t.q)).max(axis=1)
            tol = resolution(ex, fmt)
        hits = np.flatnonzero(err <= tol)
        assert len(hits), f"{fmt} target {i} ({'linear' if t.linear else 'joint'}) is no point of the plan " \
                          f"(nearest {err.min():.2e})"
        run = hits[:np.argmax(np.diff(np.r_[hits, hits[-1] + 2]) > 1) + 1]
        k = k + int(run[np.argmin(err[run])])
        points.append(k)
        k += 1
    return points


def _stage_of(traj, point):
    return next(s for s in traj.segments if s.first_point <= max(point, 1) <= s.last_point)


def _cartesian(ta, tb, step=0.001, turn=0.005):
    """TCP poses from ta to tb (exclusive of ta): straight, orientation slerped."""
    n = max(1, int(math.ceil(max(np.linalg.norm(tb[:3, 3] - ta[:3, 3]) / step,
                                 Rotation.from_matrix(ta[:3, :3].T @ tb[:3, :3]).magnitude() / turn))))
    s = np.linspace(0, 1, n + 1)[1:]
    out = np.repeat(np.eye(4)[None], n, axis=0)
    out[:, :3, :3] = Slerp([0, 1], Rotation.from_matrix([ta[:3, :3], tb[:3, :3]]))(s).as_matrix()
    out[:, :3, 3] = ta[:3, 3] + s[:, None] * (tb[:3, 3] - ta[:3, 3])
    return out


def _interp(ta, tb, s):
    """The pose a fraction s from ta to tb: position on the line, orientation slerped."""
    out = np.eye(4)
    out[:3, 3] = ta[:3, 3] + s * (tb[:3, 3] - ta[:3, 3])
    out[:3, :3] = Slerp([0, 1], Rotation.from_matrix([ta[:3, :3], tb[:3, :3]]))(s).as_matrix()
    return out


def replay(ex, prog, fmt):
    """The program as the controllers move it, replayed by the planner's verification:
    joint lines between joint targets, straight TCP lines between linear targets (solved by
    IK from where the arm stands, each step seeded with the one before: a linear move keeps
    the configuration), the planned gripper stages at the gripper actions, and a raster
    through the region each blended corner may cut (joint space for joint vias, the TCP's
    triangle for linear ones). Returns (problems, dense path, configuration on arrival at
    each target, the configurations of each linear move)."""
    planner, traj = ex["planner"], ex["result"].trajectory
    names, cols = traj.joint_names, _cols(ex)
    points = match(ex, prog, fmt)
    grip = [s for s in traj.segments if s.stage.removeprefix("regrasp_") in GRIP]
    full, segs, events, arrived, linear_q = [traj.positions[0].copy()], [], [], {}, []

    def add(configs, seg_like, stage=None):
        first = len(full)
        full.extend(configs)
        segs.append(Segment(seg_like.keyframe_index, seg_like.keyframe_type, seg_like.object_id,
                            stage or seg_like.stage, first, len(full) - 1))

    def joint_line(qa, qb, step=0.002):
        n = max(1, int(math.ceil(np.abs(qb - qa).max() / step)))
        return [qa + (qb - qa) * s for s in np.linspace(0, 1, n + 1)[1:]]

    def solve(poses, q):
        out = []
        for t in poses:
            sols = planner.arm.ik(t, link=planner.tcp, seed=q[cols])
            assert sols, f"{fmt}: no IK on a linear move"
            nq = q.copy()
            nq[cols] = sols[0]
            assert np.abs(nq - q).max() < 0.1, f"{fmt}: the configuration jumps on a linear move"
            out.append(nq)
            q = nq
        return out

    g = 0
    for i, step in enumerate(prog.steps):
        if step[0] != "move":
            seg = grip[g]
            g += 1
            pts = traj.positions[seg.first_point:seg.last_point + 1].copy()
            pts[:, cols] = full[-1][cols]
            add(list(pts), seg)
            kind = seg.stage.removeprefix("regrasp_")
            if kind in ("close", "release"):
                events.append((len(full) - 1, "attach" if kind == "close" else "detach", seg.object_id,
                               planner.attach_link))
            continue
        k = step[1]
        t = prog.targets[k]
        here = full[-1].copy()
        seg = _stage_of(traj, points[k])
        if t.linear:
            path = solve(_cartesian(_fk_tcp(ex, here)[0], _world(ex, t)), here)
            add(path, seg)
            linear_q.append(np.array(path))
        elif k > 0:
            there = here.copy()
            there[cols] = t.q
            add(joint_line(here, there), seg)
        arrived[k] = full[-1].copy()
        if 0 < k < len(prog.targets) - 1 and not t.stop:
            nxt = _stage_of(traj, points[k] + 1)
            strict = "transport" if nxt.stage in ("lift", "place") else nxt.stage
            v = full[-1].copy()
            pos = v.copy()
            if t.linear:        # the TCP's triangle v + a (m1 - v) + b (m2 - v), orientation likewise
                tv = _fk_tcp(ex, v)[0]
                m1 = _interp(tv, _fk_tcp(ex, arrived[k - 1])[0], 0.5)
                m2 = _interp(tv, _world(ex, prog.targets[k + 1]), 0.5)
                across = Rotation.from_matrix(tv[:3, :3].T @ m2[:3, :3])
                rows = max(2, int(math.ceil(np.linalg.norm(m1[:3, 3] - tv[:3, 3]) / 0.002)) + 1)
                for r, a in enumerate(np.linspace(0, 1, rows)):
                    start = _interp(tv, m1, a)
                    end = start.copy()
                    end[:3, 3] = start[:3, 3] + (m2[:3, 3] - tv[:3, 3])
                    end[:3, :3] = (Rotation.from_matrix(start[:3, :3]) * across).as_matrix()
                    for e in ((start, end) if r % 2 == 0 else (end, start)):
                        path = solve(_cartesian(_fk_tcp(ex, pos)[0], e, 0.002, 0.01), pos)
                        add(path, nxt, strict)
                        pos = path[-1]
                back = solve(_cartesian(_fk_tcp(ex, pos)[0], tv, 0.002, 0.01), pos)
                add(back, nxt, strict)
                assert np.abs(full[-1] - v).max() < 1e-3, f"{fmt}: the corner's raster came back elsewhere"
                full[-1] = v.copy()
            else:               # joint space, as test_export_program's replay
                qv = np.asarray(t.q)
                before = arrived[k - 1][cols]
                after = np.asarray(prog.targets[k + 1].q) if not prog.targets[k + 1].linear else qv
                m1, m2 = (before + qv) / 2, (after + qv) / 2
                rows = max(2, int(math.ceil(np.abs(m1 - qv).max() / 0.004)) + 1)
                for r, a in enumerate(np.linspace(0, 1, rows)):
                    ends = [qv + a * (m1 - qv), qv + a * (m1 - qv) + (m2 - qv)]
                    for e in (ends if r % 2 == 0 else ends[::-1]):
                        n2 = pos.copy()
                        n2[cols] = e
                        add(joint_line(pos, n2), nxt, strict)
                        pos = n2
                add(joint_line(pos, v), nxt, strict)
    q = np.array(full)
    vmax = np.array([planner.model.joints[j].velocity for j in names])
    dt = np.maximum(np.max(np.abs(np.diff(q, axis=0)) / vmax, axis=1) * 1.2, 1e-4)
    dense = Trajectory(names, np.concatenate([[0.0], np.cumsum(dt)]), q, np.zeros_like(q), np.zeros_like(q), segs)
    problems = planner.verify(dense, events, ex["objects"], ex["targets"])
    return problems, dense, arrived, linear_q


def _linear(prog):
    return [(i, t) for i, t in enumerate(prog.targets) if t.linear]


# -------------------------------------------------------------------------------- tests
@pytest.mark.parametrize("fmt", FORMATS)
def test_path_stages_are_linear_moves_on_the_planned_path(exported, fmt):
    prog = parse(exported, fmt)
    traj = exported["result"].trajectory
    points = match(exported, prog, fmt)
    assert points[0] == 0 and points[-1] == len(traj) - 1
    lin = _linear(prog)
    assert lin, f"{fmt}: no linear moves"
    # exactly the targets inside path stages are linear; their stage ends are targets
    for (i, t), p in zip(enumerate(prog.targets), points):
        in_path = _stage_of(traj, p).stage in PATHS and i > 0
        assert t.linear == in_path, f"{fmt} target {i} (point {p}, stage {_stage_of(traj, p).stage})"
    for s in traj.segments:
        if s.stage in PATHS:
            assert s.last_point in points, f"{fmt}: the {s.stage} stage's end is not a target"
            assert prog.targets[points.index(s.last_point)].stop
    # the held object's gripper state is unchanged: no output switches between linear moves
    actions = gripper_actions(exported, prog)
    for action, step in actions:
        assert prog.steps[step - 1][0] == "move"
        assert prog.targets[prog.steps[step - 1][1]].stop
    plan_actions = [s.stage for s in traj.segments if s.stage in GRIP]
    assert [a for a, _ in actions] == ["close" if a == "close" else "open" for a in plan_actions]
    # the linear targets are planned TCP poses (position within 0.1 mm: match(); orientation)
    tcp = _planned_tcp(exported)
    for (i, t) in lin:
        p = points[i]
        ang = Rotation.from_matrix(tcp[p][:3, :3].T @ _world(exported, t)[:3, :3]).magnitude()
        assert ang < 2e-4, f"{fmt} target {i}: orientation {ang:.2e} rad from the plan's"
    # the tool is the cell's TCP in tool0 (RAPID tooldata, KRL TOOL_LFD)
    planner = exported["planner"]
    lt = planner.model.link_transforms({})
    tool = np.linalg.inv(lt["tool0"]) @ lt[planner.tcp]
    if fmt == "rapid":
        assert np.allclose(np.array(prog.tool["trans_mm"]) / 1000, tool[:3, 3], atol=1e-6)
        assert np.allclose(readers._quaternion(prog.tool["quat"], "tool"), tool[:3, :3], atol=1e-6)
    if fmt == "krl":
        f = prog.tool
        assert np.allclose(readers._zyx(f["A"], f["B"], f["C"]), tool[:3, :3], atol=1e-5)
        assert np.allclose(np.array([f["X"], f["Y"], f["Z"]]) / 1000, tool[:3, 3], atol=1e-6)


@pytest.mark.parametrize("fmt", FORMATS)
def test_linear_moves_run_at_the_path_speed(exported, fmt):
    prog = parse(exported, fmt)
    traj = exported["result"].trajectory
    points = match(exported, prog, fmt)
    tcp = _planned_tcp(exported)[:, :3, 3]
    example = exported["example"]
    for i, t in _linear(prog):
        stage = _stage_of(traj, points[i]).stage
        if example == "valve":
            # the TCP's speed along its circle: the angular rate (0.5 rad/s) times its radius
            axis = np.array([0.60, 0.15])
            want = 0.5 * float(np.linalg.norm(tcp[points[i]][:2] - axis))
        else:
            want = {"trajectory": 0.05 if example == "marker" else 0.1, "insert": 0.01}[stage]
        got = t.tcp_speed
        tol = 0.0005 + (0.0005 if fmt == "tp" else 0.0)            # TP writes whole mm/sec
        assert abs(got - want) <= max(tol, 0.01 * want), f"{fmt} move {i} ({stage}): {got * 1000:.1f} mm/s, " \
            f"the path's {want * 1000:.1f} mm/s"


@pytest.mark.parametrize("fmt", FORMATS)
def test_program_with_linear_moves_replays_collision_free(exported, fmt):
    prog = parse(exported, fmt)
    problems, dense, arrived, lines = replay(exported, prog, fmt)
    lines = [_fk_tcp(exported, q)[:, :3, 3] for q in lines]
    assert problems == [], problems
    assert len(dense) > 10 * len(prog.targets)
    # a linear move arrives in the planned configuration (the controller keeps it: no flip)
    traj = exported["result"].trajectory
    points = match(exported, prog, fmt)
    for i, t in _linear(prog):
        err = np.abs(arrived[i] - traj.positions[points[i]]).max()
        assert err < 1e-3, f"{fmt} linear move {i} arrives {err:.2e} rad from the planned configuration"
    # the read-back lines stay on the planned TCP path (within the path tolerance)
    planned = _planned_tcp(exported)[:, :3, 3]
    dev = max(float(_to_polyline(x, planned).max()) for x in lines)
    assert dev <= 0.001 + 1e-6, f"{fmt}: the linear moves come {dev * 1000:.2f} mm off the planned TCP path"
    print(f"\n{exported['example']} {exported['cell']} {fmt}: {len(prog.targets)} moves, {len(_linear(prog))} linear "
          f"({sum(1 for _, t in _linear(prog) if not t.stop)} blended); read-back lines within "
          f"{dev * 1000:.3f} mm of the planned TCP path")


@pytest.mark.parametrize("fmt", FORMATS)
def test_configuration_data_is_the_planned_configuration(exported, fmt):
    """confdata (RAPID), ///RCONF (INFORM) and CONFIG (TP) name the configuration the arm is
    in at each linear target, by the vendors' rules written out here; KRL's FRAME targets
    carry none (a CP motion keeps the configuration it starts in)."""
    prog = parse(exported, fmt)
    traj = exported["result"].trajectory
    points = match(exported, prog, fmt)
    for i, t in _linear(prog):
        deg = np.degrees(traj.positions[points[i]][_cols(exported)])   # these cells count as the URDF does
        if fmt == "rapid":
            cf1, cf4, cf6, cfx = t.config
            assert (cf1, cf4, cf6) == tuple(int(math.floor(deg[j] / 90.0)) for j in (0, 3, 5))
            # in front of axis 1 and of the lower arm (these plans), bit 0 the sign of axis 5
            assert cfx == (1 if deg[4] < 0 else 0), (cfx, deg)
        elif fmt == "inform":
            flip, lower, back, r180, t180, s180 = t.config[:6]
            assert flip == (1 if deg[4] < 0 else 0) and lower == 0 and back == 0
            assert (r180, t180, s180) == tuple(int(abs(deg[j]) >= 180) for j in (3, 5, 0))
        elif fmt == "tp":
            turn = [int(math.copysign(math.floor((abs(deg[j]) + 180) / 360), deg[j])) for j in (0, 3, 5)]
            assert t.config == ("F" if deg[4] >= 0 else "N", "U", "T", *turn), (t.config, deg)
        else:
            assert t.config is None


@pytest.mark.parametrize("exported", [("marker", c) for c in usecase.CELLS], indirect=True,
                         ids=[f"marker-{c}" for c in usecase.CELLS])
def test_the_square_is_drawn_within_a_millimetre(exported):
    """The marker's square: every linear target, and the lines the program moves along,
    put the marker within 1 mm of the square (and of the straight approach above its first
    corner); the four corners are targets where the arm stops."""
    traj = exported["result"].trajectory
    close = next(s for s in traj.segments if s.stage == "close")
    t_close = _fk_tcp(exported, traj.positions[close.last_point])[0]
    grasp = np.linalg.inv(t_close) @ exported["objects"]["marker"].pose        # the marker in the TCP frame
    above = (SQUARE_X0, -0.05, SQUARE_Z + 0.03)
    poly = np.array([above] + [(x, y, SQUARE_Z) for x, y in SQUARE] + [above])
    for fmt in FORMATS:
        prog = parse(exported, fmt)
        lin = _linear(prog)
        pos = np.array([(_world(exported, t) @ grasp)[:3, 3] for _, t in lin])
        err = _to_polyline(pos, poly)
        assert err.max() <= 0.001, f"{fmt}: a target puts the marker {err.max() * 1000:.2f} mm off the square"
        for x, y in SQUARE[:4]:
            near = np.linalg.norm(pos - [x, y, SQUARE_Z], axis=1)
            i = int(np.argmin(near))
            assert near[i] <= 0.001 and lin[i][1].stop, f"{fmt}: corner ({x}, {y}) is no stop of the program"
        assert len(lin) == 6, f"{fmt}: {len(lin)} linear moves (down, four sides, up)"
        # the lines the program moves the marker along (solved by IK from the read-back targets)
        _, _, _, lines = replay(exported, prog, fmt)
        drawn = (_fk_tcp(exported, np.vstack(lines)) @ grasp)[:, :3, 3]
        err = _to_polyline(drawn, poly)
        assert len(drawn) > 300 and err.max() <= 0.001, f"{fmt}: the marker moves {err.max() * 1000:.2f} mm off"
        print(f"\n{exported['cell']} {fmt}: {len(lin)} linear moves; targets within {_to_polyline(pos, poly).max() * 1e3:.3f} "
              f"mm of the square, the drawn lines within {err.max() * 1000:.3f} mm")


def test_reduction_figures(exported):
    st = exported["reduction"].stats
    assert st.verified and st.linear_moves >= 1
    assert st.max_path_deviation_m <= 0.001 and st.max_path_deviation_rad <= 0.01
    print(f"\n{exported['example']} {exported['cell']}: {st.moves} moves ({st.linear_moves} linear, {st.blended} "
          f"blended, {st.stops} stops), {st.gripper_actions} gripper actions from {st.planned_points} points; path "
          f"deviation {st.max_path_deviation_m * 1000:.3f} mm / {st.max_path_deviation_rad:.4f} rad, joint moves "
          f"{st.max_deviation_m * 1000:.2f} mm, corner regions {st.max_corner_deviation_m * 1000:.1f} mm; clearance "
          f"{st.clearance_m * 1000:.1f} mm (plan {st.planned_clearance_m * 1000:.1f}); {st.checked_configurations} "
          f"states in {st.check_seconds:.2f} s")


# ------------------------------------------------------------- the readers have teeth
MUTATIONS = {
    "rapid": [("MoveL p", "MoveL q", "not a declared robtarget"),
              ("ConfL \\On;", "ConfL \\Off;", "ConfL"),
              ("vLin50 := [50,500,5000,1000]", "vLin50 := [50,500,5000]", "a speeddata is")],
    "inform": [("MOVL C00005 V=50.0", "MOVJ C00005 VJ=50.00", "rectangular"),
               ("///RECTAN", "///PULSE", "RECTAN"),
               (" V=50.0 ", " V=5000.0 ", "V is")],
    "krl": [("$BASE=$NULLFRAME", "", "before \\$BASE"),
            ("LIN XP", "LIN YP", "FRAME target")],
    "tp": [("mm/sec FINE", "mm/sec FAST", "not an instruction"),
           ("CONFIG : 'N", "CONFIG : 'X", "joint-representation")],
}


@pytest.mark.parametrize("exported", [("marker", "gp8")], indirect=True, ids=["marker-gp8"])
@pytest.mark.parametrize("fmt", FORMATS)
def test_readers_reject_broken_linear_moves(exported, fmt):
    out, cell = exported["out"], exported["cell"]
    paths = [out / f"{cell}{SUFFIX[fmt]}"] + ([out / f"{cell}.dat"] if fmt == "krl" else [])
    original = {p: p.read_bytes().decode("ascii") for p in paths}
    try:
        parse(exported, fmt)
        for old, new, why in MUTATIONS[fmt]:
            for p, text in original.items():
                if old in text:
                    p.write_bytes(text.replace(old, new, 1).encode("ascii"))
                    break
            else:
                pytest.fail(f"mutation {old!r} does not apply")
            with pytest.raises(readers.GrammarError, match=why):
                parse(exported, fmt)
            for p, text in original.items():
                p.write_bytes(text.encode("ascii"))
    finally:
        for p, text in original.items():
            p.write_bytes(text.encode("ascii"))


# ------------------------------------------------ pick and place: exactly as before
# the exporter as it was before linear moves (issue 25, item 6); move it on only with a change
# that is meant to alter pick-and-place programs
BEFORE = "e0286f9"
EXPORT = "src/lfd_task_planner/src/lfd_task_planner/export"


def _exporter_before(tmp_path):
    """The export package of commit BEFORE, imported beside the current one."""
    files = subprocess.run(["git", "-C", str(REPO), "ls-tree", "--name-only", f"{BEFORE}:{EXPORT}"],
                           capture_output=True, text=True)
    if files.returncode != 0:
        pytest.skip(f"commit {BEFORE} is not in this clone's history")
    folder = tmp_path / "export_before"
    folder.mkdir()
    for name in files.stdout.split():
        if name.endswith(".py"):
            text = subprocess.run(["git", "-C", str(REPO), "show", f"{BEFORE}:{EXPORT}/{name}"], capture_output=True,
                                  text=True, check=True).stdout
            (folder / name).write_text(text)
    name = "lfd_task_planner._export_before"
    spec = importlib.util.spec_from_file_location(name, folder / "__init__.py", submodule_search_locations=[str(folder)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("cell", usecase.CELLS)
def test_pick_and_place_exports_exactly_as_before(cell, tmp_path):
    import datetime
    before = _exporter_before(tmp_path)
    planner = usecase.planner(cell)
    objects, origin = usecase.workcell()
    task = mtdf.parse(TASK_TEXT, scene_objects=set(objects))
    result = planner.plan(task, objects, origin, {j: 0.0 for j in planner.model.joint_names}, budget=30.0)
    assert result.code == 1, result.message
    raw = settings(cell)
    raw.setdefault("inform", {}).setdefault("pulses_per_degree", TEST_PULSES)
    date = datetime.datetime(2026, 1, 2, 3, 4, 5)
    now = cell_from_planner(planner, cell, raw)
    then = before.cell_from_planner(planner, cell, raw)
    red_now = reduce(load_plan(result), now, objects)
    red_then = before.reduce(before.load_plan(result), then, objects)
    assert red_now.stats.linear_moves == 0
    for fmt in FORMATS:
        kw = {"date": date} if fmt in ("inform", "tp") else {}
        a = write_program(red_now, now, fmt, name=cell, **kw)
        b = before.write_program(red_then, then, fmt, name=cell, **kw)
        assert a == b, f"{cell} {fmt}: the pick-and-place program changed"
