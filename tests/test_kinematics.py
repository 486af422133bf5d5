"""Robot model FK, analytic (OPW) and numeric IK: the ROS-free core, no master."""
import math
import os
from pathlib import Path

import numpy as np
import PyKDL as kdl
import pytest

from lfd_task_planner.kinematics import opw
from lfd_task_planner.kinematics.kdl_ik import from_frame, to_jnt_array, to_kdl_chain
from lfd_task_planner.kinematics import ArmKinematics, IkLinkError
from lfd_task_planner.description.model import RobotModel, RobotModelError

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
CELLS = {"gp8": REPO / "robots/gp8/urdf/gp8_cell.xacro",
         "irb1600": REPO / "robots/irb1600/urdf/irb1600_cell.xacro"}
SUPPORT = {"gp8": "motoman_gp8_support/urdf/gp8.xacro",
           "irb1600": "abb_irb1600_support/urdf/irb1600_6_12.xacro"}
# the classic OPW lengths of both arms as their data sheets give them
OPW_LENGTHS = {"gp8": dict(a1=0.040, a2=-0.040, b=0.0, c1=0.330, c2=0.345, c3=0.340, c4=0.080),
               "irb1600": dict(a1=0.150, a2=0.0, b=0.0, c1=0.4865, c2=0.475, c3=0.600, c4=0.065)}


@pytest.fixture(scope="module", params=sorted(CELLS))
def cell(request):
    model = RobotModel.from_file(CELLS[request.param])
    return request.param, model, ArmKinematics(model)


@pytest.fixture(scope="module")
def support_path():
    if not SHARED.is_dir():
        pytest.skip("../shared is absent")
    path = str(SHARED / "ros-industrial")
    if path not in os.environ.get("ROS_PACKAGE_PATH", ""):
        os.environ["ROS_PACKAGE_PATH"] = os.environ.get("ROS_PACKAGE_PATH", "") + ":" + path
    return SHARED / "ros-industrial"


def random_configs(chain, n, seed=0):
    return np.random.default_rng(seed).uniform(chain.lower, chain.upper, (n, chain.dof))


@pytest.mark.parametrize("name", sorted(CELLS))
def test_fk_of_every_link_matches_support_package(support_path, name):
    ours = RobotModel.from_file(CELLS[name])
    theirs = RobotModel.from_file(support_path / SUPPORT[name], )
    assert set(theirs.joint_names) <= set(ours.joint_names)
    common = [l for l in theirs.links if l in ours.links]
    assert len(common) == len(theirs.links), "every support link exists in the cell"
    rng = np.random.default_rng(7)
    for _ in range(50):
        lo, hi = theirs.limits()
        q = dict(zip(theirs.joint_names, rng.uniform(lo, hi)))
        a, b = ours.link_transforms(q), theirs.link_transforms(q)
        for link in common:
            assert np.abs(a[link] - b[link]).max() < 1e-9, link


@pytest.mark.parametrize("name", sorted(CELLS))
def test_chain_fk_agrees_with_kdl_and_batch(support_path, name):
    model = RobotModel.from_file(support_path / SUPPORT[name])
    chain = model.chain("base_link", "tool0")
    kdl_chain = to_kdl_chain(chain)          # the solver keeps a C++ reference: keep it alive
    solver = kdl.ChainFkSolverPos_recursive(kdl_chain)
    qs = random_configs(chain, 100)
    batch = chain.fk_batch(qs)
    tree = model.link_transforms_batch(chain.joint_names, qs)["tool0"]
    for q, tb, tt in zip(qs, batch, tree):
        frame = kdl.Frame()
        solver.JntToCart(to_jnt_array(q), frame)
        t = chain.fk(q)
        assert np.abs(from_frame(frame) - t).max() < 1e-12
        assert np.abs(tb - t).max() < 1e-12 and np.abs(tt - t).max() < 1e-12


def test_analytic_solver_chosen_and_parameters_derived(cell):
    name, _, kin = cell
    assert kin.method == "analytic", kin.reason
    params = kin.analytic.geometry.parameters()
    for key, value in OPW_LENGTHS[name].items():
        assert params[key] == pytest.approx(value, abs=1e-9), key


def test_every_solution_round_trips(cell):
    _, _, kin = cell
    chain = kin.chain
    for q in random_configs(chain, 300, seed=3):
        t = chain.fk(q)
        sols = kin.ik(t, seed=q, all_solutions=True)
        assert sols, q
        assert np.abs(sols[0] - q).max() < 1e-6, "nearest to the seed comes first"
        dists = [np.sum((s - q) ** 2) for s in sols]
        assert dists == sorted(dists)
        for s in sols:
            assert chain.within_limits(s)
            assert np.abs(chain.fk(s) - t).max() < 1e-9


def test_solutions_include_turns_within_limits(cell):
    _, _, kin = cell
    chain = kin.chain
    q = np.zeros(6)
    q[5] = 0.5          # joint 6 spans more than 2*pi on both arms
    sols = kin.ik(chain.fk(q), seed=q, all_solutions=True)
    sixes = sorted({round(s[5], 6) for s in sols if np.abs(s[:5] - q[:5]).max() < 1e-6})
    expected = [round(v, 6) for v in (0.5 - 2 * math.pi, 0.5, 0.5 + 2 * math.pi)
                if chain.lower[5] <= v <= chain.upper[5]]
    assert sixes == expected


def test_unreachable_pose_has_no_solution(cell):
    _, _, kin = cell
    t = np.eye(4)
    t[:3, 3] = (5.0, 0.0, 0.5)
    assert kin.ik(t) == []
    assert kin.analytic.base_solutions(t[:3, 3], t[:3, :3]).shape == (0, 6)


def test_ik_for_tcp_link(cell):
    _, _, kin = cell
    for q in random_configs(kin.chain, 50, seed=5):
        t = kin.fk(q, link="tcp")
        sol = kin.ik(t, link="tcp", seed=q)[0]
        assert np.abs(kin.fk(sol, link="tcp") - t).max() < 1e-9
    with pytest.raises(IkLinkError):
        kin.ik(np.eye(4), link="left_finger")      # moved by a finger joint
    with pytest.raises(IkLinkError):
        kin.ik(np.eye(4), link="no_such_link")


def test_accept_filter_skips_rejected_solutions(cell):
    _, _, kin = cell
    q = random_configs(kin.chain, 1, seed=9)[0]
    t = kin.fk(q)
    everything = kin.ik(t, seed=q, all_solutions=True)
    first = kin.ik(t, seed=q, accept=lambda s: np.abs(s - q).max() > 1e-6)[0]
    assert np.abs(first - everything[1]).max() < 1e-12


def test_batched_ik_matches_single(cell):
    _, _, kin = cell
    qs = random_configs(kin.chain, 500, seed=11)
    ts = kin.chain.fk_batch(qs)
    sols, ok = kin.analytic.nearest_batch(ts[:, :3, 3], ts[:, :3, :3], qs)
    assert ok.all()
    assert np.abs(sols - qs).max() < 1e-6


def test_numeric_ik_reaches_poses_within_limits(cell):
    _, model, _ = cell
    kin = ArmKinematics(model, method="numeric")
    assert kin.method == "numeric"
    solved = 0
    for q in random_configs(kin.chain, 30, seed=13):
        t = kin.chain.fk(q)
        sols = kin.ik(t, seed=np.zeros(6), timeout=0.5)
        if sols:
            solved += 1
            assert kin.chain.within_limits(sols[0])
            assert np.abs(kin.chain.fk(sols[0])[:3, 3] - t[:3, 3]).max() < 1e-6
    assert solved >= 28


def test_non_opw_chain_falls_back_to_numeric(cell):
    """A chain the OPW class does not cover (base to link_4: four joints) is refused by the
    analytic derivation with the reason, and falls back to the numeric solver."""
    _, model, _ = cell
    chain = model.chain("base_link", "link_4_r" if "link_4_r" in model.links else "link_4")
    with pytest.raises(opw.NotOpwError, match="6 revolute"):
        opw.derive(chain)
    kin = ArmKinematics(model, tip="link_4_r" if "link_4_r" in model.links else "link_4")
    assert kin.method == "numeric" and "6 revolute" in kin.reason


def test_bad_descriptions_are_named():
    with pytest.raises(RobotModelError, match="cannot parse"):
        RobotModel.from_xml("<robot name='x'><link name='a'/><joint name='j' type='revolute'>")
    xml = ("<robot name='x'><link name='a'/><link name='b'/>"
           "<joint name='j' type='fixed'><parent link='a'/><child link='c'/></joint></robot>")
    with pytest.raises(RobotModelError, match="unknown link 'c'"):
        RobotModel.from_xml(xml)
    model = RobotModel.from_file(CELLS["gp8"])
    with pytest.raises(RobotModelError, match="not below"):
        model.chain("tool0", "base_link")


def test_offset_wrist_uses_numeric_ik():
    """A 6-axis arm whose wrist axes do not meet (joint 6 moved 3 cm sideways) is not OPW:
    the derivation says so, and the numeric solver reaches its poses within limits."""
    from lfd_task_planner.description.model import expand_xacro
    xml = expand_xacro(CELLS["gp8"])
    start = xml.index('<joint name="joint_6_t"')
    end = xml.index("</joint>", start)
    block = xml[start:end]
    shifted = block.replace('xyz="0 0 0"', 'xyz="0 0.03 0"', 1)
    assert shifted != block
    model = RobotModel.from_xml(xml[:start] + shifted + xml[end:])
    kin = ArmKinematics(model)
    assert kin.method == "numeric" and "do not intersect" in kin.reason
    solved = 0
    for q in random_configs(kin.chain, 20, seed=21):
        t = kin.chain.fk(q)
        sols = kin.ik(t, seed=np.zeros(6), timeout=0.5)
        if sols:
            solved += 1
            assert np.abs(kin.chain.fk(sols[0])[:3, 3] - t[:3, 3]).max() < 1e-6
    assert solved >= 19
