"""compare_robots' reach for arms that are not 6-axis OPW arms (issue 23.2): the reach is the
largest shoulder to wrist-centre distance, the shoulder the frame of the link the second
joint moves, the wrist centre the frame of the link the last-but-one joint moves
(figures._arm_points). Two synthetic arms whose reach is known by hand: an iiwa-like 7-axis
arm with every offset along z (the wrist centre at joint 6, not joint 5: the iiwa was ruled
out as reaching 0.42 m where it reaches 0.82 m) and a UR5-like 6-axis arm with shoulder and
elbow offsets (not OPW: numeric IK). Core objects and compare_robots on a cell generate_cell
makes of the 7-axis arm; no ROS master."""
import math
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from lfd_task_planner.description.model import RobotModel
from lfd_task_planner.kinematics import ArmKinematics
from lfd_task_planner.task import figures as fig

REPO = Path(__file__).resolve().parents[1]
TASK = REPO / "tests/data/usecase_task.mtdf.yaml"
SCENE = REPO / "src/lfd_scene_sync/scenes/usecase_workcell.yaml"

#: LBR iiwa 14 R820's joint origins (kuka_experimental): each on the previous joint's z axis
IIWA_Z = [0.1575, 0.2025, 0.2045, 0.2155, 0.1845, 0.2155, 0.081]
IIWA_AXES = ["0 0 1", "0 1 0", "0 0 1", "0 1 0", "0 0 1", "0 1 0", "0 0 1"]
IIWA_LIMITS = [170, 120, 170, 120, 170, 120, 175]                 # deg
#: shoulder (link_2) to elbow (link_4) and elbow to wrist centre (link_6), straight at joint 4 = 0
IIWA_REACH = (IIWA_Z[2] + IIWA_Z[3]) + (IIWA_Z[4] + IIWA_Z[5])    # 0.42 + 0.40 = 0.82 m
#: the old definition (the frame of joint 5's link, link_5): shoulder to link_5, straight
IIWA_OLD = (IIWA_Z[2] + IIWA_Z[3]) + IIWA_Z[4]                     # 0.6045 m

#: UR5 (ur_description): (parent, child, xyz, rpy, axis)
UR5 = [("base_link", "shoulder_link", "0 0 0.089159", "0 0 0", "0 0 1"),
       ("shoulder_link", "upper_arm_link", "0 0.13585 0", "0 1.570796 0", "0 1 0"),
       ("upper_arm_link", "forearm_link", "0 -0.1197 0.425", "0 0 0", "0 1 0"),
       ("forearm_link", "wrist_1_link", "0 0 0.39225", "0 1.570796 0", "0 1 0"),
       ("wrist_1_link", "wrist_2_link", "0 0.093 0", "0 0 0", "0 0 1"),
       ("wrist_2_link", "wrist_3_link", "0 0 0.09465", "0 0 0", "0 1 0")]
#: the shoulder is upper_arm_link, the wrist centre wrist_2_link. In upper_arm_link's frame the
#: elbow, wrist 1 and (with it) wrist 2 turn about y: the wrist centre is at
#: (0.39225 sin q3, -0.1197 + 0.093, 0.425 + 0.39225 cos q3), farthest at q3 = 0
UR5_REACH = math.hypot(0.425 + 0.39225, -0.1197 + 0.093)           # 0.81769 m
#: the frame of the link before (wrist_1_link, joint 4): 8 mm farther, off the wrist's axis
UR5_JOINT4 = math.hypot(0.425 + 0.39225, -0.1197)


def _link(name, radius=0.045):
    return (f'<link name="{name}"><collision><geometry><sphere radius="{radius}"/></geometry></collision>'
            f'<visual><geometry><sphere radius="{radius}"/></geometry></visual></link>')


def _joint(name, parent, child, xyz, rpy, axis, limit):
    return (f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>'
            f'<limit lower="{-limit:.6f}" upper="{limit:.6f}" effort="100" velocity="1.5"/></joint>')


def iiwa_like_urdf():
    """Seven revolute joints, every origin on the previous joint's z axis (as the iiwa), tool0
    on the flange; a cylinder along each segment for generate_cell's collision checks."""
    parts = ['<robot name="iiwa_like">', _link("base_link", 0.08)]
    parent = "base_link"
    for i, (z, axis, lim) in enumerate(zip(IIWA_Z, IIWA_AXES, IIWA_LIMITS), start=1):
        child = f"link_{i}"
        nxt = IIWA_Z[i] if i < len(IIWA_Z) else 0.045
        parts.append(f'<link name="{child}"><collision><origin xyz="0 0 {nxt / 2:.5f}"/><geometry>'
                     f'<cylinder radius="0.05" length="{max(nxt - 0.03, 0.01):.5f}"/></geometry></collision></link>')
        parts.append(_joint(f"joint_a{i}", parent, child, f"0 0 {z}", "0 0 0", axis, math.radians(lim)))
        parent = child
    parts.append('<link name="tool0"/><joint name="joint_a7-tool0" type="fixed"><parent link="link_7"/>'
                 '<child link="tool0"/><origin xyz="0 0 0.045"/></joint></robot>')
    return "".join(parts)


def ur5_like_urdf():
    parts = ['<robot name="ur5_like">', _link("base_link", 0.06)]
    names = ["shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3"]
    for name, (parent, child, xyz, rpy, axis) in zip(names, UR5):
        parts += [_link(child), _joint(f"{name}_joint", parent, child, xyz, rpy, axis, 2 * math.pi)]
    parts.append('<link name="tool0"/><joint name="wrist_3-tool0" type="fixed"><parent link="wrist_3_link"/>'
                 '<child link="tool0"/><origin xyz="0 0.0823 0" rpy="-1.570796 0 0"/></joint></robot>')
    return "".join(parts)


def _old_reach(arm, samples=3000, seed=0):
    """The reach as it was before df78d21: the wrist centre the frame of joint 5's link."""
    chain = arm.chain
    lo = np.where(np.isfinite(chain.lower), chain.lower, -math.pi)
    hi = np.where(np.isfinite(chain.upper), chain.upper, math.pi)
    qs = np.random.default_rng(seed).uniform(lo, hi, size=(samples, len(lo)))
    tf = arm.model.link_transforms_batch(chain.joint_names, qs)
    d = tf[chain.joints[min(4, chain.dof - 1)].child][:, :3, 3] - tf[chain.joints[1].child][:, :3, 3]
    return float(np.linalg.norm(d, axis=1).max())


def test_seven_axis_reach_is_to_the_wrist_centre_at_joint_6():
    arm = ArmKinematics(RobotModel.from_xml(iiwa_like_urdf()), "base_link", "tool0")
    assert arm.chain.dof == 7 and arm.method == "numeric"
    assert fig.arm_reach(arm) == pytest.approx(IIWA_REACH, abs=1e-3)          # 0.82 m
    # the points it is measured between: link_2 and link_6, on the joint axes
    shoulder, wrist = fig._arm_points(arm, np.zeros((1, 7)))
    assert shoulder[0] == pytest.approx([0, 0, IIWA_Z[0] + IIWA_Z[1]])
    assert wrist[0] == pytest.approx([0, 0, sum(IIWA_Z[:6])])
    # the arm tells the definitions apart: joint 5's frame gives 0.60 m (a sixth too little)
    assert _old_reach(arm) == pytest.approx(IIWA_OLD, abs=1e-3)
    assert abs(IIWA_REACH - IIWA_OLD) > 0.2


def test_six_axis_non_opw_reach_has_the_lateral_offsets():
    arm = ArmKinematics(RobotModel.from_xml(ur5_like_urdf()), "base_link", "tool0")
    assert arm.chain.dof == 6 and arm.method == "numeric", arm.reason      # shoulder/elbow offsets: not OPW
    reach = fig.arm_reach(arm)
    assert reach == pytest.approx(UR5_REACH, abs=1e-3)                       # 0.818 m
    assert abs(reach - UR5_JOINT4) > 0.005
    # the wrist-centre frame is wrist_2_link (joint 5 of 6), its lateral offset -0.0267 m kept
    shoulder, wrist = fig._arm_points(arm, np.zeros((1, 6)))
    assert np.linalg.norm(wrist[0] - shoulder[0]) == pytest.approx(UR5_REACH, abs=1e-9)


def test_compare_robots_judges_a_seven_axis_cell_by_its_reach(tmp_path):
    """The symptom as a user met it: compare_robots on a cell generate_cell made of the 7-axis
    arm reports the arm's reach as 0.82 m (the placement search's message and compare.yaml),
    not 0.60 m."""
    urdf = tmp_path / "iiwa_like.urdf"
    urdf.write_text(iiwa_like_urdf())
    cell = tmp_path / "reach7_cell"
    made = subprocess.run(["rosrun", "lfd_task_planner", "generate_cell", str(urdf), "--name", "reach7",
                           "--out", str(cell), "--samples", "2000"], capture_output=True, text=True, timeout=300)
    assert made.returncode == 0, made.stdout + made.stderr
    # a budget too short to plan: the search then says why no placement plans, with the reach
    out = subprocess.run(["rosrun", "lfd_demo", "compare_robots", "--cells", str(cell), "--task", str(TASK),
                          "--scene", str(SCENE), "--budget", "0.01", "--span", "0.15",
                          "--report", str(tmp_path / "report")], capture_output=True, text=True, timeout=300)
    assert "Traceback" not in out.stderr, out.stderr
    line = next(l for l in out.stdout.splitlines() if l.startswith("[compare] reach7: fails"))
    m = re.search(r"out of the arm's reach \(([0-9.]+) m\)", line)
    assert m and float(m.group(1)) == pytest.approx(IIWA_REACH, abs=0.006), line
    import yaml
    row = yaml.safe_load((tmp_path / "report/compare.yaml").read_text())[0]
    assert row["robot"] == "reach7" and row["reach"] == pytest.approx(IIWA_REACH, abs=1e-3), row
