"""The task planner core (no master): the use case for both cells, failures that name the
keyframe, and verification that rejects corrupted trajectories."""
import copy
from pathlib import Path

import numpy as np
import pytest

from lfd_demo import usecase
from lfd_task_planner import error_codes as ec
from lfd_task_planner import mtdf
from lfd_task_planner.task import WorldObject
from lfd_task_planner.transforms import invert, pose_to_matrix, rotation_angle_between

REPO = Path(__file__).resolve().parents[1]
TASK_TEXT = (REPO / "tests/data/usecase_task.mtdf.yaml").read_text()


@pytest.fixture(scope="module", params=usecase.CELLS)
def planned(request):
    planner = usecase.planner(request.param)
    objects, origin = usecase.workcell()
    task = mtdf.parse(TASK_TEXT, scene_objects=set(objects))
    start = {j: 0.0 for j in planner.model.joint_names}
    result = planner.plan(task, objects, origin, start, budget=30.0)
    return request.param, planner, objects, origin, task, result


def replay_object_poses(planner, objects, traj):
    """Where each box ends when the trajectory is replayed: a box is taken by the hand when
    a 'close' stage ends near it and put down when 'release' ends (from the points and
    the URDF only, not from the planner's own bookkeeping)."""
    model, tcp = planner.model, planner.tcp
    poses = {k: v.pose.copy() for k, v in objects.items()}
    held = None
    for seg in traj.segments:
        kind = seg.stage.removeprefix("regrasp_")
        if kind not in ("close", "release"):
            continue
        q = dict(zip(traj.joint_names, traj.positions[seg.last_point]))
        t_tcp = model.link_transforms(q)[tcp]
        if kind == "close":
            oid = seg.object_id
            assert np.linalg.norm(poses[oid][:3, 3] - t_tcp[:3, 3]) < 0.08, f"hand not at {oid}"
            held = (oid, invert(t_tcp) @ poses[oid])
        else:
            oid, tcp_to_obj = held
            poses[oid] = t_tcp @ tcp_to_obj
            held = None
    return poses


def test_use_case_plans_and_boxes_end_stacked(planned):
    cell, planner, objects, origin, task, result = planned
    assert result.code == ec.SUCCESS, result.message
    traj = result.trajectory
    assert traj.joint_names[-2:] == ["joint_left_finger", "joint_right_finger"]
    assert np.all(np.diff(traj.times) > 0)
    assert traj.velocities.shape == traj.positions.shape == traj.accelerations.shape
    # every keyframe has its stages, in order
    stages = [(s.keyframe_index, s.stage) for s in traj.segments]
    for i in range(0, 8, 2):
        picked = [st for k, st in stages if k == i]
        placed = [st for k, st in stages if k == i + 1]
        assert picked == ["move_to_pregrasp", "open", "approach", "close", "lift"], picked
        assert placed == ["transport", "place", "release", "retreat"], placed
    ends = replay_object_poses(planner, objects, traj)
    for kf in task.keyframes[1::2]:
        target = origin @ pose_to_matrix(kf.position, kf.orientation)
        assert np.linalg.norm(ends[kf.object][:3, 3] - target[:3, 3]) < 1e-3, (cell, kf.object)
        assert rotation_angle_between(ends[kf.object][:3, :3], target[:3, :3]) < 0.01
    heights = [ends[o][2, 3] for o in ("blue_box", "yellow_box", "red_box", "green_box")]
    assert heights == sorted(heights)


def test_trajectory_within_limits(planned):
    _, planner, _, _, _, result = planned
    traj = result.trajectory
    lo, hi = planner.model.limits(traj.joint_names)
    assert np.all(traj.positions >= lo - 1e-9) and np.all(traj.positions <= hi + 1e-9)
    assert np.all(np.abs(traj.velocities) <= planner.velocity_limits * (1 + 1e-6))


def _problems(planner, objects, origin, task, result, traj):
    targets = [(kf.object, origin @ pose_to_matrix(kf.position, kf.orientation)) for kf in task.keyframes[1::2]]
    return planner.verify(traj, result.events, objects, targets)


def test_verification_passes_the_plan_and_rejects_corruptions(planned):
    _, planner, objects, origin, task, result = planned
    good = result.trajectory
    assert _problems(planner, objects, origin, task, result, good) == []

    # a point pushed down into the table
    bad = copy.deepcopy(good)
    k = next(s for s in good.segments if s.stage == "transport").first_point + 3
    bad.positions[k, 1] += 1.2
    bad.positions[k, 2] += 1.0
    problems = _problems(planner, objects, origin, task, result, bad)
    assert problems, "a jump must be caught"
    # a velocity beyond the URDF limit
    bad = copy.deepcopy(good)
    bad.velocities[k, 0] = planner.velocity_limits[0] * 1.5
    assert any("velocity" in p for p in _problems(planner, objects, origin, task, result, bad))
    # time running backwards
    bad = copy.deepcopy(good)
    bad.times[k] = bad.times[k - 1]
    assert any("strictly increasing" in p for p in _problems(planner, objects, origin, task, result, bad))
    # the last box released 5 mm off its place pose (the whole last retreat shifted)
    bad = copy.deepcopy(good)
    release = [s for s in good.segments if s.stage == "release"][-1]
    place = [s for s in good.segments if s.stage == "place"][-1]
    bad.positions[place.first_point:release.last_point + 1, 0] += 0.01
    problems = _problems(planner, objects, origin, task, result, bad)
    assert any("from its place pose" in p for p in problems) or any("collision" in p for p in problems), problems
    # joints outside their limits
    bad = copy.deepcopy(good)
    bad.positions[k, 0] = planner.model.joints[bad.joint_names[0]].upper + 0.1
    assert any("outside" in p for p in _problems(planner, objects, origin, task, result, bad))


def _task(place_position, obj="blue_box"):
    return mtdf.parse(f"""
object_descriptors: [{obj}]
keyframes:
- {{type: pick, object_descriptor: {obj}}}
- {{type: place, object_descriptor: {obj}, place_pose: {{position: {list(place_position)}, orientation: [0, 0, 0, 1]}}}}
""")


def test_unreachable_place_names_the_keyframe():
    planner = usecase.planner("gp8")
    objects, origin = usecase.workcell()
    pedestal = np.eye(4)
    pedestal[:3, 3] = [2.5, 0.0, -0.05]                   # something to put it on, out of reach
    objects["pedestal"] = WorldObject("pedestal", pedestal, [("box", (0.2, 0.2, 0.1), np.eye(4))])
    result = planner.plan(_task([2.5, 0.0, 0.0237]), objects, np.eye(4), {}, budget=10.0)
    assert result.code == ec.NO_IK_SOLUTION
    assert result.failed_keyframe == 1 and result.trajectory is None
    assert result.message.startswith("keyframe 1 (place 'blue_box'): place pose unreachable")


def test_place_blocked_by_an_obstacle():
    planner = usecase.planner("gp8")
    objects, origin = usecase.workcell()
    spot = origin @ pose_to_matrix([0.321, -0.534, 0.0237], [0, 0, 0, 1])
    block = np.eye(4)
    block[:3, 3] = spot[:3, 3] + [0, 0, 0.04]
    objects["crate"] = WorldObject("crate", block, [("box", (0.12, 0.12, 0.12), np.eye(4))])
    result = planner.plan(_task([0.321, -0.534, 0.0237]), objects, origin, {}, budget=10.0)
    assert result.code != ec.SUCCESS and result.trajectory is None
    assert result.failed_keyframe == 1, result.message
    assert "place" in result.message


def test_box_too_wide_for_the_gripper():
    planner = usecase.planner("irb1600")
    objects, origin = usecase.workcell()
    objects["blue_box"].shapes = [("box", (0.08, 0.09, 0.0474), np.eye(4))]
    result = planner.plan(_task([0.321, -0.534, 0.0237]), objects, origin, {}, budget=5.0)
    assert result.code == ec.PLANNING_FAILED and result.failed_keyframe == 0
    assert "no grasp of 'blue_box' fits the gripper" in result.message


def test_start_state_in_collision_and_cancel():
    planner = usecase.planner("gp8")
    objects, origin = usecase.workcell()
    inside = np.eye(4)
    inside[:3, 3] = (0.0, 0.0, 0.5)
    objects["post"] = WorldObject("post", inside, [("box", (0.3, 0.3, 0.4), np.eye(4))])
    result = planner.plan(_task([0.321, -0.534, 0.0237]), objects, origin, {}, budget=5.0)
    assert result.code == ec.START_STATE_IN_COLLISION and "post" in result.message
    del objects["post"]
    result = planner.plan(_task([0.321, -0.534, 0.0237]), objects, origin, {}, budget=5.0,
                          cancelled=lambda: True)
    assert result.code == ec.PREEMPTED and result.trajectory is None


def test_supports_found_on_a_plane_floor_and_a_box():
    """An object resting on a plane (FCL cannot measure half-space distances) and on a box
    is found touching both, and not a box 5 cm away."""
    from lfd_task_planner.collision.planning_world import PlanningWorld
    planner = usecase.planner("gp8")
    world = PlanningWorld(planner.model)
    up = np.eye(4)
    up[:3, 3] = (0.5, 0.0, 0.02)
    far = np.eye(4)
    far[:3, 3] = (0.5, 0.2, 0.02)
    below = np.eye(4)
    below[:3, 3] = (0.5, 0.0, -0.02)
    world.set_world({
        "floor": WorldObject("floor", np.eye(4), [("plane", (0.0, 0.0, 1.0, 0.0), np.eye(4))]),
        "box": WorldObject("box", up, [("box", (0.04, 0.04, 0.04), np.eye(4))]),
        "plinth": WorldObject("plinth", below, [("box", (0.04, 0.04, 0.04), np.eye(4))]),
        "other": WorldObject("other", far, [("box", (0.04, 0.04, 0.04), np.eye(4))]),
    })
    assert sorted(world.objects_near("box", up, 0.002)) == ["floor", "plinth"]


def _relative(origin, pose):
    return list((invert(origin) @ pose)[:3, 3])


@pytest.mark.parametrize("case", ["into the table", "into a box waiting to be picked", "in mid-air"])
def test_physically_impossible_places_are_refused_by_name(case):
    """Places the old planner answered SUCCESS for: 10 mm into the table, 16.4 mm into
    another box (one still to be picked), 0.25 m above any support."""
    planner = usecase.planner("gp8")
    objects, origin = usecase.workcell()
    spot = [0.321, -0.534, 0.0237]
    if case == "into the table":
        where, expect, code = [spot[0], spot[1], spot[2] - 0.010], "10.0 mm into 'table'", ec.GOAL_IN_COLLISION
    elif case == "in mid-air":
        where, expect, code = [spot[0], spot[1], spot[2] + 0.25], "resting on nothing", ec.INVALID_GOAL_CONSTRAINTS
    else:
        other = _relative(origin, objects["yellow_box"].pose)
        where, expect, code = [other[0] + 0.01, other[1], other[2] + 0.0474 - 0.0164], \
            "mm into 'yellow_box'", ec.GOAL_IN_COLLISION
    result = planner.plan(_task(where), objects, origin, {}, budget=10.0)
    assert result.code == code and result.failed_keyframe == 1, result.message
    assert result.message.startswith("keyframe 1 (place 'blue_box'): the place ") and expect in result.message
    assert result.seconds < 2.0                                    # refused before any motion planning (~10 ms)
    if "yellow" in expect:
        depth = float(result.message.split("puts 'blue_box' ")[1].split(" mm")[0])
        assert 10.0 < depth < 20.0, result.message


def test_a_place_resting_on_another_box_is_accepted():
    planner = usecase.planner("gp8")
    objects, origin = usecase.workcell()
    top = _relative(origin, objects["yellow_box"].pose)
    result = planner.plan(_task([top[0], top[1], top[2] + 0.0474 + 0.0005]), objects, origin, {}, budget=10.0)
    assert result.code == ec.SUCCESS, result.message
    planner.cfg.require_support = False                            # hovering allowed when asked for
    try:
        result = planner.plan(_task([0.321, -0.534, 0.0237 + 0.05]), objects, origin, {}, budget=10.0)
        assert result.code == ec.SUCCESS, result.message
    finally:
        planner.cfg.require_support = True


@pytest.mark.parametrize("cell", ["gp8", "irb1600"])
def test_the_wrist_does_not_wind_up(cell):
    """Among the 2*pi turns and the grasp symmetries, the planner keeps every joint within
    half a turn of mid-range: in the use case and over five chained back-and-forth cycles
    (before: joint 6 reached -5.48 / +5.47 rad in the use case, 5.94 rad in the cycles)."""
    import sys
    sys.path.insert(0, str(Path(__file__).parent))
    from test_task_planner_node import long_task
    planner = usecase.planner(cell)
    objects, origin = usecase.workcell()
    task = mtdf.parse((Path(__file__).parent / "data/usecase_task.mtdf.yaml").read_text())
    for t in (task, mtdf.parse(long_task(5))):
        result = planner.plan(t, objects, origin, {}, budget=60.0)
        assert result.code == ec.SUCCESS, result.message
        q = result.trajectory.positions[:, :6]
        assert np.all(np.abs(q - planner.mid_range) <= np.pi + 1e-6), np.abs(q).max(axis=0)
        # and the accelerations as reported stay within each joint's limit (were up to 17 % over)
        qdd = np.abs(result.trajectory.accelerations[:, :6])
        assert np.all(qdd <= planner.amax_arm * (1 + 1e-6)), qdd.max(axis=0) / planner.amax_arm


def test_return_to_start_ends_the_program_where_it_began():
    planner = usecase.planner("irb1600")
    objects, origin = usecase.workcell()
    task = mtdf.parse((Path(__file__).parent / "data/usecase_task.mtdf.yaml").read_text())
    start = {j: 0.1 for j in planner.arm_joints}
    planner.cfg.return_to_start = True
    try:
        result = planner.plan(task, objects, origin, start, budget=30.0)
    finally:
        planner.cfg.return_to_start = False
    assert result.code == ec.SUCCESS, result.message
    traj = result.trajectory
    assert np.allclose(traj.positions[-1, :6], 0.1) and np.allclose(traj.velocities[-1], 0.0)
    assert traj.segments[-1].stage == "return" and traj.segments[-1].keyframe_index == 7


def _tunnel():
    """A post (4 x 4 x 12 cm) standing in a tunnel: walls left and right, a shelf 5 cm above
    it, open towards +-y. Only a grasp from the open sides takes it out, and that grasp
    cannot lay it down on its x face (the fingers would be under it)."""
    def at(x, y, z):
        t = np.eye(4)
        t[:3, 3] = (x, y, z)
        return t
    objects, _ = usecase.workcell()
    objects = {"table": objects["table"]}
    x, y, top = 0.5, 0.0, -0.001
    objects["post"] = WorldObject("post", at(x, y, top + 0.06), [("box", (0.04, 0.04, 0.12), np.eye(4))])
    for k, dx in enumerate((0.06, -0.06)):
        objects[f"wall{k}"] = WorldObject(f"wall{k}", at(x + dx, y, top + 0.08), [("box", (0.03, 0.12, 0.16), np.eye(4))])
    objects["shelf"] = WorldObject("shelf", at(x, y, top + 0.18), [("box", (0.15, 0.12, 0.02), np.eye(4))])
    task = mtdf.parse("""
object_descriptors: [post]
keyframes:
- {type: pick, object_descriptor: post}
- {type: place, object_descriptor: post, place_pose: {position: [0.5, -0.3, 0.019], orientation: [0, -0.7071068, 0, 0.7071068]}}
""")
    return objects, task


@pytest.mark.parametrize("cell", ["gp8", "irb1600"])
def test_regrasp_when_no_grasp_serves_both_pick_and_place(cell):
    """Without a regrasp the task is refused at the place; with it the post is set down on
    the table, taken again from another side, and laid down where the task says."""
    from lfd_task_planner.collision.placement import check_place
    planner = usecase.planner(cell)
    objects, task = _tunnel()
    planner.cfg.regrasp = False
    try:
        direct = planner.plan(task, objects, np.eye(4), {}, budget=20.0)
    finally:
        planner.cfg.regrasp = True
    assert direct.code == ec.NO_IK_SOLUTION and direct.failed_keyframe == 1, direct.message
    result = planner.plan(task, objects, np.eye(4), {}, budget=20.0)
    assert result.code == ec.SUCCESS, result.message
    traj = result.trajectory
    stages = [s.stage for s in traj.segments]
    assert stages[:5] == ["move_to_pregrasp", "open", "approach", "close", "lift"]
    assert stages[5:14] == ["regrasp_" + s for s in ("transport", "place", "release", "retreat", "move_to_pregrasp",
                                                     "open", "approach", "close", "lift")]
    assert stages[14:] == ["transport", "place", "release", "retreat"]
    assert [e[1] for e in result.events] == ["attach", "detach", "attach", "detach"]
    # replayed from the joint points alone: the post ends at its place pose ...
    final = replay_object_poses(planner, objects, traj)
    goal = pose_to_matrix([0.5, -0.3, 0.019], [0, -0.7071068, 0, 0.7071068])
    assert np.linalg.norm(final["post"][:3, 3] - goal[:3, 3]) < 1e-3
    assert rotation_angle_between(final["post"][:3, :3], goal[:3, :3]) < 1e-2
    # ... and was set down out of the tunnel, resting on the table, overlapping nothing
    first_release = next(s for s in traj.segments if s.stage == "regrasp_release")
    short = copy.deepcopy(traj)
    short.segments = [s for s in traj.segments if s.last_point <= first_release.last_point]
    mid = replay_object_poses(planner, objects, short)["post"]
    others = {k: (o.shapes, o.pose) for k, o in objects.items() if k != "post"}
    assert check_place("post", objects["post"].shapes, mid, others) == []
    assert np.linalg.norm(mid[:2, 3] - objects["post"].pose[:2, 3]) > 0.05
    # the dense replay (independent collision world) passes it, with both releases checked
    assert planner.verify(traj, result.events, objects, [("post", mid), ("post", goal)]) == []
    assert planner.verify(traj, result.events, objects, [("post", goal), ("post", goal)]) != []


def test_no_regrasp_spot_is_named():
    """Turning the use-case box upside down needs a grasp from below at the place and this
    gripper cannot hold it on its side on the table: refused, with the reason for both."""
    planner = usecase.planner("gp8")
    objects, origin = usecase.workcell()
    task = mtdf.parse(f"""
object_descriptors: [blue_box]
keyframes:
- {{type: pick, object_descriptor: blue_box}}
- {{type: place, object_descriptor: blue_box, place_pose: {{position: [0.321, -0.534, 0.0237], orientation: [1, 0, 0, 0]}}}}
""")
    result = planner.plan(task, objects, origin, {}, budget=10.0)
    assert result.code == ec.NO_IK_SOLUTION and result.failed_keyframe == 1
    assert "place pose unreachable" in result.message
    assert "regrasp: no free spot on the support where one grasp reaches the pick and another the place" \
        in result.message
