"""The physics check of a plan (lfd_task_planner.physics, MuJoCo) on cases with a known answer:
the use case stands on both cells (every box within 2 mm of its MTDF place after 2 s of
settling); a box set down with 60 % of its base over the edge of its support passes the
geometric place check but falls off, with 20 % it stands; a part held with too little
friction slips out at the planned acceleration (it would hold at rest) and is reported; a
tower of 6 boxes stands. The plans are the real planner's (no ROS)."""
from pathlib import Path

import numpy as np
import pytest

from lfd_demo import usecase
from lfd_task_planner import error_codes as ec
from lfd_task_planner import mtdf
from lfd_task_planner.collision.placement import check_place
from lfd_task_planner.physics import PhysicsConfig, check_task, place_targets
from lfd_task_planner.physics.model import build
from lfd_task_planner.task import WorldObject

REPO = Path(__file__).resolve().parents[1]
TASK_TEXT = (REPO / "tests/data/usecase_task.mtdf.yaml").read_text()
TABLE_TOP = -0.001                  # the use-case table's top (base_link frame)
CUBE = 0.04                         # m, within the gripper's 0.030 .. 0.044 grasp widths


def at(x, y, z):
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def box(oid, size, x, y, z=None, kind="box"):
    """A box resting on the table at (x, y) unless z (its centre) is given."""
    z = TABLE_TOP + size[2] / 2 if z is None else z
    return WorldObject(oid, at(x, y, z), [("box", tuple(size), np.eye(4))], kind)


def table():
    return WorldObject("table", at(0.2, 0.0, -0.376), [("box", (1.2, 1.4, 0.75), np.eye(4))], "table")


def pick_place(oid, position, first=0):
    return [mtdf.Keyframe(first, "pick", oid),
            mtdf.Keyframe(first + 1, "place", oid, position=np.array(position, float),
                          orientation=np.array([0.0, 0.0, 0.0, 1.0]))]


@pytest.fixture(scope="module")
def gp8():
    return usecase.planner("gp8")


def plan(planner, task, objects, origin=np.eye(4)):
    result = planner.plan(task, objects, origin, {}, budget=30.0)
    assert result.code == ec.SUCCESS, result.message
    return result


@pytest.mark.parametrize("cell", usecase.CELLS)
def test_use_case_stands_on_both_cells(cell):
    planner = usecase.planner(cell)
    objects, origin = usecase.workcell()
    task = mtdf.parse(TASK_TEXT, scene_objects=set(objects))
    result = plan(planner, task, objects, origin)
    physics = check_task(planner, result, task, objects, origin)
    assert physics.ok, physics.message
    boxes = ("blue_box", "yellow_box", "red_box", "green_box")
    assert tuple(physics.objects) == boxes                     # the task's order; the table is fixed
    for oid in boxes:
        o = physics.objects[oid]
        assert o.verdict == "stands", o.text
        assert o.error < 0.002, (cell, o.text)
        assert o.angle < 0.05 and o.slip < 0.002, (cell, o.text)
    assert physics.tracking < 0.002                             # the servoed arm follows the plan
    assert physics.simulated >= result.trajectory.duration + 2.0 - 1e-6
    assert "4 placed objects stand" in physics.message


def _edge_scene(overhang):
    """A cube taken from the table and set down on a 10 cm pedestal with `overhang` of its
    base beyond the pedestal's edge (the edge towards the robot, at x = 0.55)."""
    objects = {"table": table(), "pedestal": box("pedestal", (0.1, 0.2, 0.1), 0.6, 0.0, kind="fixture"),
               "cube": box("cube", (CUBE, CUBE, CUBE), 0.45, 0.3)}
    position = (0.55 + CUBE / 2 - overhang * CUBE, 0.0, TABLE_TOP + 0.1 + CUBE / 2)
    return objects, mtdf.Task(["cube"], pick_place("cube", position)), position


@pytest.mark.parametrize("overhang, stands", [(0.6, False), (0.2, True)])
def test_overhang_over_an_edge(gp8, overhang, stands):
    objects, task, position = _edge_scene(overhang)
    # today's geometric check accepts both places: no penetration, a support right below
    scene = {k: (o.shapes, o.pose) for k, o in objects.items()}
    assert check_place("cube", objects["cube"].shapes, at(*position), scene) == []
    result = plan(gp8, task, objects)
    physics = check_task(gp8, result, task, objects, np.eye(4))
    cube = physics.objects["cube"]
    assert physics.ok is stands, physics.message
    if stands:
        assert cube.verdict == "stands" and cube.error < 0.002, cube.text
    else:
        # its centre of mass lies 4 mm beyond the edge: it tips off and lands on the table
        assert cube.verdict == "fell", cube.text
        assert cube.drop > 0.05, cube.text
        assert cube.text.startswith("keyframe 1 (place 'cube'): fell off"), cube.text
        assert physics.problems == [cube]


def test_too_little_friction_slips_at_the_planned_acceleration(gp8):
    objects = {"table": table(), "cube": box("cube", (CUBE, CUBE, CUBE), 0.45, 0.3)}
    task = mtdf.Task(["cube"], pick_place("cube", (0.55, -0.1, TABLE_TOP + CUBE / 2)))
    result = plan(gp8, task, objects)
    mu = 0.01
    cfg = PhysicsConfig(properties={"cube": {"friction": mu}})
    # the known answer: two fingers at their 20 N (URDF effort) hold 2 mu 20 N = 0.40 N by
    # friction, more than the cube's weight (0.31 N): it would hang at rest, but not under the
    # plan's accelerations while it is held
    mass = cfg.density * CUBE ** 3
    grip = 2 * mu * gp8.model.joints["joint_left_finger"].effort
    weight = mass * cfg.gravity
    assert weight < grip
    tr = result.trajectory
    attach, detach = [e[0] for e in result.events]
    tcp = gp8.model.link_transforms_batch(tr.joint_names, tr.positions)[gp8.tcp][:, :3, 3]
    acc = np.gradient(np.gradient(tcp, tr.times, axis=0), tr.times, axis=0)[attach:detach]
    needed = mass * np.linalg.norm(acc + [0.0, 0.0, cfg.gravity], axis=1)   # inertia + weight
    assert needed.max() > grip
    physics = check_task(gp8, result, task, objects, np.eye(4), cfg)
    cube = physics.objects["cube"]
    assert not physics.ok
    assert cube.verdict == "slipped" and cube.slip > 0.01, cube.text
    assert "slipped" in cube.text and "in the fingers during transport" in cube.text, cube.text
    # the same plan with the default friction (0.6) holds and stands
    held = check_task(gp8, result, task, objects, np.eye(4))
    assert held.ok and held.objects["cube"].slip < 0.002, held.message


def test_a_tower_of_six_boxes_stands(gp8):
    spots = [(0.45, 0.3), (0.45, -0.3), (0.30, 0.47), (0.30, -0.47), (0.25, 0.35), (0.25, -0.35)]
    objects, keyframes = {"table": table()}, []
    for i, (x, y) in enumerate(spots):
        oid = f"cube{i}"
        objects[oid] = box(oid, (CUBE, CUBE, CUBE), x, y)
        keyframes += pick_place(oid, (0.5, 0.0, TABLE_TOP + CUBE / 2 + i * CUBE), 2 * i)
    task = mtdf.Task([f"cube{i}" for i in range(6)], keyframes)
    result = plan(gp8, task, objects)
    physics = check_task(gp8, result, task, objects, np.eye(4))
    assert physics.ok, physics.message
    assert len(physics.objects) == 6
    for i in range(6):
        o = physics.objects[f"cube{i}"]
        assert o.verdict == "stands" and o.error < 0.002 and o.keyframe == 2 * i + 1, o.text
    assert physics.objects["cube5"].final[2, 3] > TABLE_TOP + 5.4 * CUBE      # the top is still on top


def test_model_states_what_it_models(gp8):
    """The MJCF: fingers as force-capped slides, the arm as hinges, the table fixed, the task's
    objects free with the documented defaults or their own mass and friction."""
    import mujoco

    objects, origin = usecase.workcell()
    cfg = PhysicsConfig(properties={"red_box": {"mass": 0.2, "friction": 0.3}})
    xml, arm, fingers = build(gp8.model, objects, {"blue_box", "red_box"}, cfg)
    m = mujoco.MjModel.from_xml_string(xml)
    assert arm == gp8.arm_joints and fingers == ["joint_left_finger", "joint_right_finger"]
    assert m.jnt_type[m.joint("joint_left_finger").id] == mujoco.mjtJoint.mjJNT_SLIDE
    assert m.jnt_type[m.joint("joint_1_s").id] == mujoco.mjtJoint.mjJNT_HINGE
    assert np.allclose(m.actuator_forcerange[m.actuator("pos/joint_left_finger").id], (-20.0, 20.0))
    free = {m.body(m.jnt_bodyid[j]).name for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE}
    assert free == {"object/blue_box", "object/red_box"}           # table, yellow, green fixed here
    assert m.body_mass[m.body("object/red_box").id] == pytest.approx(0.2)
    blue = objects["blue_box"].shapes[0][1]
    assert m.body_mass[m.body("object/blue_box").id] == pytest.approx(cfg.density * np.prod(blue))
    red_geom = next(g for g in range(m.ngeom) if m.geom_bodyid[g] == m.body("object/red_box").id)
    assert m.geom_friction[red_geom][0] == pytest.approx(0.3)
    assert m.opt.gravity[2] == pytest.approx(-9.81)
    targets = place_targets(mtdf.parse(TASK_TEXT, scene_objects=set(objects)), origin)
    assert [kf for _, kf in targets.values()] == [1, 3, 5, 7]
