"""Per-joint limits (joint_limits.yaml), blending between gripper actions, and the cycle
figures (lower bound, standing time): the properties, not the speed targets (those are in
bench/plan_bench.py)."""
from pathlib import Path

import numpy as np
import pytest
import yaml

from lfd_task_planner.task import blending, joint_limits, timing

REPO = Path(__file__).resolve().parents[1]


# joint_limits.yaml ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def gp8_model():
    from lfd_demo import usecase
    from lfd_task_planner.description.model import RobotModel
    return RobotModel.from_file(usecase.cell_paths("gp8")[0])


def test_the_cells_files_follow_moveits_convention_and_name_their_sources(gp8_model):
    for cell in ("gp8", "irb1600"):
        path = REPO / "robots" / cell / "config/joint_limits.yaml"
        data = yaml.safe_load(path.read_text())
        arm = yaml.safe_load((REPO / "robots" / cell / "config/joint_names.yaml").read_text())["controller_joint_names"]
        assert list(data["joint_limits"]) == arm
        for entry in data["joint_limits"].values():
            assert entry["has_velocity_limits"] is True and entry["max_velocity"] > 0
            assert entry["has_acceleration_limits"] is True and entry["max_acceleration"] > 0
        assert "placeholder" in data["source"]["acceleration"] and "controller" in data["source"]["acceleration"]
        assert joint_limits.read_joint_limits(path).keys() == set(arm)


def test_write_then_read_gives_the_urdf_velocities_and_the_given_accelerations(tmp_path, gp8_model):
    joints = ["joint_1_s", "joint_2_l"]
    path = joint_limits.write_joint_limits(tmp_path, gp8_model, "test source", joints=joints,
                                           accelerations={"joint_1_s": 12.5})
    assert path == tmp_path / "config/joint_limits.yaml"
    lim = joint_limits.read_joint_limits(path)
    assert lim["joint_1_s"].max_velocity == pytest.approx(gp8_model.joints["joint_1_s"].velocity)
    assert lim["joint_1_s"].max_acceleration == 12.5
    assert lim["joint_2_l"].max_acceleration == pytest.approx(
        gp8_model.joints["joint_2_l"].velocity / joint_limits.TIME_TO_MAX_VELOCITY, rel=1e-5)
    v, a = joint_limits.arm_limits(gp8_model, joints, lim, velocity_scaling=0.5)
    assert v[0] == pytest.approx(0.5 * gp8_model.joints["joint_1_s"].velocity) and a[0] == 12.5
    assert joint_limits.arm_limits(gp8_model, joints, lim, acceleration=3.0)[1] == [3.0, 3.0]


@pytest.mark.parametrize("entry, key", [
    ({"has_velocity_limits": True}, "joint_limits.j.max_velocity: missing"),
    ({"has_acceleration_limits": True, "max_acceleration": -1}, "joint_limits.j.max_acceleration"),
    ({"has_acceleration_limits": "yes", "max_acceleration": 1}, "joint_limits.j.has_acceleration_limits"),
    ({"has_velocity_limits": True, "max_velocity": float("nan")}, "joint_limits.j.max_velocity"),
])
def test_a_bad_entry_is_refused_naming_its_key(entry, key):
    with pytest.raises(joint_limits.JointLimitsError, match=key.replace(".", r"\.")):
        joint_limits.from_mapping({"joint_limits": {"j": entry}})


def test_off_limits_fall_back_and_a_velocity_above_the_urdf_is_refused(gp8_model):
    lim = joint_limits.from_mapping({"joint_limits": {"joint_1_s": {"has_velocity_limits": False, "max_velocity": 0,
                                                                    "has_acceleration_limits": False}}})
    v, a = joint_limits.arm_limits(gp8_model, ["joint_1_s"], lim)
    assert v == [gp8_model.joints["joint_1_s"].velocity] and a == [joint_limits.DEFAULT_ACCELERATION]
    too_fast = {"joint_1_s": joint_limits.JointLimit(max_velocity=100.0)}
    with pytest.raises(joint_limits.JointLimitsError, match="above the URDF"):
        joint_limits.arm_limits(gp8_model, ["joint_1_s"], too_fast)


# the lower bound ---------------------------------------------------------------------------

@pytest.mark.parametrize("d", [0.01, 0.3, 2.0, 7.0])
def test_rest_to_rest_time_is_the_exact_straight_move(d):
    ts = timing.straight_move([0.0], [d], [2.0], [5.0], 0.01)[0]
    assert blending.rest_to_rest_time(d, 2.0, 5.0) == pytest.approx(ts[-1], rel=1e-9)


def test_a_joint_that_turns_back_must_stop_so_its_bound_grows():
    there = blending.joint_minimum_time([0.0, 1.0], 2.0, 5.0)
    back = blending.joint_minimum_time([0.0, 0.5, 0.0], 2.0, 5.0)
    assert back == pytest.approx(2 * blending.rest_to_rest_time(0.5, 2.0, 5.0))
    assert back > there * 0.99
    # a wiggle below the merge threshold does not count as a turn (merging only lowers the
    # bound): one run over the whole travel, not two rest-to-rest moves
    wiggle = blending.joint_minimum_time([0.0, 0.5, 0.5 - 1e-6, 1.0], 2.0, 5.0)
    assert wiggle == pytest.approx(blending.rest_to_rest_time(1.0 + 2e-6, 2.0, 5.0), rel=1e-12)
    assert wiggle < 2 * blending.rest_to_rest_time(0.5, 2.0, 5.0)


# blending a section ------------------------------------------------------------------------

def test_a_corner_of_a_free_motion_is_rounded_tangentially_and_straight_stages_are_kept():
    approach = np.linspace([1.0, 1.0, 0.0], [1.0, 1.0, -0.2], 9)
    free = free_path = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    from lfd_task_planner.task.free_motion import densify
    free = densify(free_path, 0.05)
    sp = blending.section_path(["transport", "place"], [free, approach], max_blend=0.3)
    pts = sp.points
    assert len(sp.blends) == 2 and not sp.stops
    # every approach point is still on the path, in order, at the end
    assert np.allclose(pts[-len(approach):], approach)
    # the path stays continuous, and turns gently everywhere (no corner left)
    d = np.diff(pts, axis=0)
    assert np.linalg.norm(d, axis=1).max() <= 0.051
    n = np.linalg.norm(d, axis=1)
    turns = np.arccos(np.clip(np.sum(d[:-1] * d[1:], axis=1) / (n[:-1] * n[1:]), -1.0, 1.0))
    assert max(turns) < 0.35
    # the rounded corner keeps within the blend's reach of the vertex
    assert np.linalg.norm(pts - [1.0, 0.0, 0.0], axis=1).min() > 0.01
    unblended = blending.section_path(["transport", "place"], [free, approach], blend=False)
    assert len(unblended.stops) == 2 and not unblended.blends


# the planner: limits, stops, collisions, straight lines --------------------------------------

@pytest.fixture(scope="module", params=["gp8", "irb1600"])
def plans(request):
    from lfd_demo import usecase
    from lfd_task_planner import mtdf
    from lfd_task_planner.task import PlannerConfig
    out = {}
    for blend in (False, True):
        planner = usecase.planner(request.param, PlannerConfig(blend=blend))
        objects, origin = usecase.workcell()
        task = mtdf.parse((REPO / "tests/data/usecase_task.mtdf.yaml").read_text(), set(objects))
        result = planner.plan(task, objects, origin, {}, budget=60.0)
        assert result.code == 1, result.message
        out[blend] = (planner, result)
    return out


@pytest.mark.parametrize("blend", [False, True])
def test_the_program_keeps_each_joints_limits_and_stands_still_where_the_gripper_acts(plans, blend):
    planner, result = plans[blend]
    traj = result.trajectory
    arm = planner.arm_cols
    assert np.all(np.abs(traj.velocities[:, arm]) <= planner.vmax_arm * (1 + 1e-6))
    assert np.all(np.abs(traj.accelerations[:, arm]) <= planner.amax_arm * (1 + 1e-6))
    fingers = planner.finger_cols
    assert np.all(np.abs(traj.accelerations[:, fingers]) <= planner.amax_fingers * (1 + 1e-6))
    grip = [s for s in traj.segments if blending.stage_kind(s.stage) in blending.GRIPPER_STAGES]
    assert sum(blending.stage_kind(s.stage) == "close" for s in grip) == 4
    assert sum(blending.stage_kind(s.stage) == "release" for s in grip) == 4
    for s in grip:
        a, b = max(0, s.first_point - 1), s.last_point
        assert np.abs(traj.velocities[a:b + 1][:, arm]).max() == 0.0
        assert np.ptp(traj.positions[a:b + 1][:, arm], axis=0).max() == 0.0
    # every attach and detach event sits on the last point of its close / release
    ends = {s.last_point: blending.stage_kind(s.stage) for s in grip}
    for point, kind, _, _ in result.events:
        assert ends[point] == ("close" if kind == "attach" else "release")


@pytest.mark.parametrize("blend", [False, True])
def test_the_lower_bound_is_below_the_cycle_and_standing_covers_the_gripper(plans, blend):
    planner, result = plans[blend]
    f = blending.cycle_figures(result.trajectory, planner.arm_cols, planner.vmax_arm, planner.amax_arm,
                               planner.finger_cols, planner.vmax_fingers, planner.amax_fingers)
    assert 0 < f.lower_bound <= f.duration
    assert f.standing >= f.gripper_time - 1e-9 and f.standing < f.duration
    assert f.arm_moves == 24


def test_a_blended_program_is_collision_free_and_its_straight_stages_within_tolerance(plans):
    planner, result = plans[True]
    traj = result.trajectory
    # an independent replay (the planner's own verification, on a fresh world)
    from lfd_demo import usecase
    from lfd_task_planner import mtdf
    from lfd_task_planner.transforms import pose_to_matrix
    objects, origin = usecase.workcell()
    task = mtdf.parse((REPO / "tests/data/usecase_task.mtdf.yaml").read_text(), set(objects))
    targets = [(k.object, origin @ pose_to_matrix(k.position, k.orientation)) for k in task.keyframes[1::2]]
    assert planner.verify(traj, result.events, objects, targets) == []
    # straight stages: the TCP within 2 mm of its planned line (through the end at the object,
    # along the tool axis for approach and retreat, vertical for lift and place), except within
    # blend_zone of the end that meets a free motion
    cfg, gd = planner.cfg, planner.gd
    length = {"approach": gd.approach_distance, "retreat": gd.retreat_distance, "lift": gd.lift_distance,
              "place": gd.approach_distance}
    checked = 0
    for seg in traj.segments:
        kind = blending.stage_kind(seg.stage)
        if not blending.is_straight(seg.stage):
            continue
        q = traj.positions[seg.first_point:seg.last_point + 1][:, planner.arm_cols]
        t = [planner.arm.fk(qq, planner.tcp) for qq in q]
        x = np.array([tt[:3, 3] for tt in t])
        at_object = t[-1] if kind in ("approach", "place") else planner.arm.fk(
            traj.positions[seg.first_point - 1][planner.arm_cols], planner.tcp)
        u = -at_object[:3, 2] if kind in ("approach", "retreat") \
            else np.array([0.0, 0.0, 1.0])
        rel = x - at_object[:3, 3]
        along = rel @ u
        off = np.linalg.norm(rel - np.outer(along, u), axis=1)
        outside = along < length[kind] - cfg.blend_zone
        checked += int(outside.sum())
        assert off[outside].max(initial=0.0) <= 0.002, (seg.stage, off, along)
    assert checked > 50


def test_blending_shrinks_a_blend_that_a_replay_finds_colliding(plans):
    """Program.build: a finding inside a blend halves it and re-times (until a stop)."""
    planner, _ = plans[True]
    from lfd_task_planner.task.verify import Finding
    from types import SimpleNamespace
    kf = SimpleNamespace(index=0, type="pick", object="box")
    prog = blending.Program(["a", "b", "c"], np.zeros(3), [0, 1, 2], [], [1.0] * 3, [4.0] * 3, [], [], 0.02,
                            blend=True, max_blend=0.3)
    prog.arm("move_to_pregrasp", kf, np.array([[0, 0, 0], [1.0, 0, 0], [1.0, 1.0, 0]]))
    calls = []

    def verify(traj, events):
        calls.append(traj.duration)
        # "collide" wherever the path cuts the corner by more than 1 cm
        d = np.linalg.norm(traj.positions - [1.0, 0.0, 0.0], axis=1).min()
        return [Finding("blend collides", int(np.argmin(np.linalg.norm(traj.positions - [1.0, 0, 0], axis=1))))] \
            if d > 0.01 else []
    traj, events, problems = prog.build(verify)
    assert not problems and len(calls) >= 2
    assert np.linalg.norm(traj.positions - [1.0, 0.0, 0.0], axis=1).min() <= 0.01
