"""MTDF v2 keyframe kinds planned on both cells (the examples of tests/data), and executed on
the simulated controller: a marker draws a 10 cm square (tip path within 1 mm, 50 mm/s within
5 % on the straight parts), glue along the top edges of the stacked use-case boxes, a valve
lever turned 90 degrees, a peg inserted; and each refusal names the keyframe, the pose and
the cause (no IK along the path, a speed the joints cannot keep)."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lfd_demo import usecase
from lfd_task_planner import mtdf
from lfd_task_planner.task import PlannerConfig
from lfd_task_planner.task.keyframes import KINDS
from lfd_task_planner.transforms import invert

DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="module", params=usecase.CELLS)
def planner(request):
    return usecase.planner(request.param, PlannerConfig())


def plan(planner, example, scene, edit=None, budget=30.0):
    objects, origin = usecase.workcell(DATA / scene)
    task = mtdf.parse((DATA / example).read_text(), set(objects))
    if edit:
        task = edit(task)
    return planner.plan(task, objects, origin, {}, budget=budget), task, objects, origin


def held_poses(result, obj):
    """Per trajectory point, the pose of `obj` while it is held (None elsewhere): from the
    attach event, as the verification replays it."""
    tr = result.trajectory
    model_tf = None
    out = [None] * len(tr.times)
    attach = [e for e in result.events if e[2] == obj]
    for (k0, kind0, _, link), (k1, kind1, _, _) in zip(attach[::2], attach[1::2]):
        assert (kind0, kind1) == ("attach", "detach")
        model_tf = result_model(tr, link)
        to_obj = invert(model_tf[k0]) @ result.start_poses[obj]
        for k in range(k0, k1 + 1):
            out[k] = model_tf[k] @ to_obj
    return out


def result_model(tr, link):
    return _MODEL["model"].link_transforms_batch(tr.joint_names, tr.positions)[link]


_MODEL = {}


@pytest.fixture(autouse=True)
def _model(planner):
    _MODEL["model"] = planner.model


def object_path(planner, result, objects, obj):
    result.start_poses = {k: v.pose for k, v in objects.items()}
    return held_poses(result, obj)


def segment(result, stage):
    return next(s for s in result.trajectory.segments if s.stage == stage)


def polyline_distance(points, corners):
    """Distance of each point to the polyline through `corners`."""
    best = np.full(len(points), np.inf)
    for a, b in zip(corners[:-1], corners[1:]):
        u = b - a
        s = np.clip((points - a) @ u / (u @ u), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (a + s[:, None] * u), axis=1))
    return best


def execute(planner, result):
    """Runs the plan on the simulated controller back-end (its clock 50 x real time) through
    the control server's checks; the robot ends where the plan does."""
    from lfd_robot_control.joints import JointSet
    from lfd_robot_control.server import ControlServer
    from lfd_robot_control.simulated_robot import SimulatedBackend
    tr = result.trajectory
    model = planner.model
    joints = JointSet.from_model(model, planner.arm_joints)
    clock = {"t": 0.0}
    start = np.array([dict(zip(tr.joint_names, tr.positions[0])).get(n, 0.0) for n in joints.names])
    backend = SimulatedBackend(joints, initial=start, clock=lambda: clock["t"])
    server = ControlServer(joints, backend)
    res = server.execute(tr.joint_names, [list(p) for p in tr.positions], [list(v) for v in tr.velocities],
                         list(tr.times))
    assert res.ok, res.message
    clock["t"] += tr.times[-1] + 0.1
    assert not backend.busy()
    end = dict(zip(tr.joint_names, tr.positions[-1]))
    assert np.allclose(backend.state().positions[joints.index(tr.joint_names)], [end[n] for n in tr.joint_names],
                       atol=1e-9)


def test_every_kind_is_registered_by_name():
    assert {"pick", "place", "release", "trajectory", "articulate", "insert"} <= set(KINDS)
    roles = {k.name: k.role for k in KINDS.values()}
    assert roles["pick"] == "start" and roles["place"] == roles["release"] == "end"
    assert all(KINDS[k].object_path is not None for k in ("trajectory", "articulate", "insert"))


def test_a_marker_draws_a_10_cm_square(planner):
    r, task, objects, origin = plan(planner, "draw_square_v2.mtdf.yaml", "drawing_scene.yaml")
    assert r.code == 1, r.message
    stages = [s.stage for s in r.trajectory.segments]
    assert "trajectory" in stages and stages.index("trajectory") < stages.index("place")
    poses = object_path(planner, r, objects, "marker")
    seg = segment(r, "trajectory")
    ks = range(seg.first_point - 1, seg.last_point + 1)
    tip = np.array([(poses[k] @ np.array([0.0, 0.0, -0.06, 1.0]))[:3] for k in ks])
    t = r.trajectory.times[seg.first_point - 1:seg.last_point + 1]
    corners = np.array([origin[:3, :3] @ p.position + origin[:3, 3] for p in _poses(task.keyframes[1])])
    corners[:, 2] -= 0.06
    on = tip[:, 2] < corners[0, 2] + 5e-5                        # on the paper (not the approach or lift-off)
    assert on.sum() > 100
    err = polyline_distance(tip[on], corners)
    assert err.max() <= 0.001, err.max()
    assert np.linalg.norm(tip[on][0] - corners[0]) < 0.001 and np.linalg.norm(tip[on][-1] - corners[-1]) < 0.001
    # speed on the straight parts: 1 cm or more from every corner
    v = np.linalg.norm(np.diff(tip, axis=0), axis=1) / np.diff(t)
    mid = (tip[1:] + tip[:-1]) / 2
    far = on[1:] & on[:-1] & (np.min(np.linalg.norm(mid[:, None] - corners[None], axis=2), axis=1) > 0.01)
    assert far.sum() > 100
    assert np.all(np.abs(v[far] - 0.05) <= 0.05 * 0.05), (v[far].min(), v[far].max())
    execute(planner, r)


def _poses(kf):
    return [type("P", (), {"position": p[:3], "orientation": p[3:]}) for p in np.asarray(kf.poses)]


def test_glue_goes_round_the_top_box_of_the_stack(planner):
    r, task, objects, origin = plan(planner, "glue_edges_v2.mtdf.yaml", "glue_scene.yaml", budget=60.0)
    assert r.code == 1, r.message
    poses = object_path(planner, r, objects, "glue_nozzle")
    seg = segment(r, "trajectory")
    tip = np.array([(poses[k] @ np.array([0.0, 0.0, -0.04, 1.0]))[:3]
                    for k in range(seg.first_point - 1, seg.last_point + 1)])
    corners = np.array([origin[:3, :3] @ p.position + origin[:3, 3] for p in _poses(task.keyframes[9])])
    corners[:, 2] -= 0.04
    on = tip[:, 2] < corners[0, 2] + 5e-5
    assert polyline_distance(tip[on], corners).max() <= 0.001
    # 5 mm above the green box's top face, all the way round
    green = next(kf for kf in task.keyframes if kf.type == "place" and kf.object == "green_box")
    t_green = origin @ _matrix(green.position, green.orientation)
    up = np.argmax(np.abs(t_green[2, :3]))
    top = t_green[2, 3] + 0.06 / 2 if up == 2 else t_green[2, 3] + [0.0518, 0.034, 0.06][up] / 2
    assert np.allclose(tip[on][:, 2], top + 0.005, atol=0.001)
    execute(planner, r)


def _matrix(p, q):
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(q).as_matrix()
    m[:3, 3] = p
    return m


def test_a_valve_lever_is_turned_90_degrees_and_let_go(planner):
    r, task, objects, origin = plan(planner, "turn_valve_v2.mtdf.yaml", "valve_scene.yaml")
    assert r.code == 1, r.message
    stages = [s.stage for s in r.trajectory.segments]
    assert stages[-3:] == ["articulate", "release", "retreat"] and "lift" not in stages
    poses = object_path(planner, r, objects, "valve_lever")
    detach = next(e[0] for e in r.events if e[1] == "detach")
    start, end = objects["valve_lever"].pose, poses[detach]
    axis_point = origin[:3, 3] + task.keyframes[1].axis_point
    turn = Rotation.from_rotvec([0.0, 0.0, np.pi / 2]).as_matrix()
    assert np.allclose(end[:3, 3], axis_point + turn @ (start[:3, 3] - axis_point), atol=1e-3)
    assert np.allclose(end[:3, :3], turn @ start[:3, :3], atol=1e-3)
    # the lever's pivot stays put: every pose on the circle
    seg = segment(r, "articulate")
    radius = [np.linalg.norm((poses[k][:3, 3] - axis_point)[:2]) for k in range(seg.first_point, seg.last_point + 1)]
    assert np.ptp(radius) < 1e-3
    execute(planner, r)


def test_a_peg_is_inserted_and_let_go(planner):
    r, task, objects, origin = plan(planner, "insert_peg_v2.mtdf.yaml", "peg_scene.yaml")
    assert r.code == 1, r.message
    stages = [s.stage for s in r.trajectory.segments]
    assert stages[-4:] == ["trajectory", "insert", "release", "retreat"]
    poses = object_path(planner, r, objects, "peg")
    seg = segment(r, "insert")
    z = [poses[k][2, 3] for k in (seg.first_point - 1, seg.last_point)]
    assert z[0] - z[1] == pytest.approx(0.04, abs=1e-3)
    t = r.trajectory.times[seg.last_point] - r.trajectory.times[seg.first_point - 1]
    assert t == pytest.approx(0.04 / 0.01, rel=0.1)          # 10 mm/s with its ramps
    execute(planner, r)


def test_a_pose_out_of_reach_is_refused_naming_it(planner):
    def far(task):
        kf = task.keyframes[1]
        poses = np.array(kf.poses, float)
        poses[3, 0] += 1.5
        return dataclasses.replace(task, keyframes=[task.keyframes[0], dataclasses.replace(kf, poses=poses),
                                                    task.keyframes[2]])
    r, *_ = plan(planner, "draw_square_v2.mtdf.yaml", "drawing_scene.yaml", edit=far)
    assert r.code != 1 and r.failed_keyframe == 1
    assert "keyframe 1 (trajectory 'marker', stage 'trajectory')" in r.message
    # the path's own pose index: the planner's path has its approach as pose 0, so the MTDF's pose 2 -> 3
    assert "pose 3 of the path" in r.message, r.message


def test_a_speed_the_joints_cannot_keep_is_refused_with_the_fastest(planner):
    def fast(task):
        kf = dataclasses.replace(task.keyframes[1], speed=2.0)
        return dataclasses.replace(task, keyframes=[task.keyframes[0], kf, task.keyframes[2]])
    r, *_ = plan(planner, "draw_square_v2.mtdf.yaml", "drawing_scene.yaml", edit=fast)
    assert r.code != 1 and r.failed_keyframe == 1
    assert "speed 2 m/s is not reachable" in r.message and "the fastest this arm follows the path is" in r.message
    fastest = float(r.message.split("the fastest this arm follows the path is ")[1].split()[0])
    assert 0.05 < fastest < 2.0

    def at(task):
        kf = dataclasses.replace(task.keyframes[1], speed=fastest * 0.99)
        return dataclasses.replace(task, keyframes=[task.keyframes[0], kf, task.keyframes[2]])
    r, *_ = plan(planner, "draw_square_v2.mtdf.yaml", "drawing_scene.yaml", edit=at)
    assert r.code == 1, r.message
