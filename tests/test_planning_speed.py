"""The planner's speed-ups keep its answers (issue 24): the broad phase's cylinder test never
drops a contact FCL reports, the checker's pair lists stay bounded, OMPL's batched motion
validator checks the states OMPL's own checks, and the start-up warm-up leaves the planner
as it found it. No ROS master; no timing bounds (the figures are bench/plan_bench.py's)."""
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lfd_task_planner.collision import CollisionChecker
from lfd_task_planner.description import srdf
from lfd_task_planner.description.model import RobotModel

REPO = Path(__file__).resolve().parents[1]


def cell(name):
    model = RobotModel.from_file(REPO / f"robots/{name}/urdf/{name}_cell.xacro")
    return model, srdf.parse((REPO / f"robots/{name}/config/{name}.srdf").read_text()).disabled_pairs()


def scattered(checker, rng, count=25):
    """Cylinders, boxes and spheres at random poses around the arm (none touching the cell
    at the zero configuration, where the arm stands up)."""
    home = np.zeros(len(checker.joint_names))
    for i in range(count):
        kind = ("cylinder", "box", "sphere")[i % 3]
        dims = {"cylinder": (rng.uniform(0.02, 0.1), rng.uniform(0.05, 0.4)),
                "box": tuple(rng.uniform(0.02, 0.3, 3)), "sphere": (rng.uniform(0.02, 0.1),)}[kind]
        t = np.eye(4)
        t[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        r, a = rng.uniform(0.3, 0.9), rng.uniform(-np.pi, np.pi)
        t[:3, 3] = (r * np.cos(a), r * np.sin(a), rng.uniform(0.0, 0.9))
        checker.set_object(f"o{i}", [(kind, dims, np.eye(4))], t)
        if checker.in_collision(home):
            checker.remove_object(f"o{i}")


@pytest.mark.parametrize("name", ["gp8", "irb1600"])
@pytest.mark.parametrize("padding", [0.0, 0.02])
def test_broad_phase_keeps_every_contact_fcl_reports(name, padding):
    """Every checked pair tested by FCL directly (no broad phase) against the checker's
    answer, over random configurations among cylinders: the same answer for each, and the
    sample holds contacts of cylinders (the wrist's, the objects') so the test can fail."""
    model, disabled = cell(name)
    checker = CollisionChecker(model, disabled, padding=padding)
    rng = np.random.default_rng(7)
    scattered(checker, rng)
    lo, hi = model.limits(checker.joint_names)
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    qs = rng.uniform(lo, hi, (150 if padding else 800, len(lo)))
    got = checker.in_collision_batch(qs)
    tb = checker._table()
    ps = tb.check
    poses, _ = checker._broad(tb, qs, ps)
    truth = np.zeros(len(qs), bool)
    cylinder_contacts = 0
    for n in range(len(qs)):
        for k in range(len(ps.a)):
            if checker._touching(tb, poses, n, ps.a[k], ps.b[k], ps.padl[k]):
                truth[n] = True
                kinds = (tb.elements[ps.a[k]].geometry.kind, tb.elements[ps.b[k]].geometry.kind)
                cylinder_contacts += "cylinder" in kinds
    assert cylinder_contacts > (5 if padding else 20)
    assert 0 < truth.sum() < len(qs)
    np.testing.assert_array_equal(got, truth)


def test_pair_lists_stay_bounded_and_come_back():
    """An attach / detach that returns to a layout reuses its pair list, and a checker keeps
    at most _MAX_PAIR_SETS lists however many layouts it sees."""
    from lfd_task_planner.collision import checker as module
    model, disabled = cell("gp8")
    checker = CollisionChecker(model, disabled)
    checker.add_box("box", (0.04, 0.04, 0.04), np.eye(4))
    q = np.zeros(len(checker.joint_names))
    checker.in_collision(q)
    first = checker._tables.check
    checker.attach("box", "gripper_base", [("box", (0.04, 0.04, 0.04), np.eye(4))])
    checker.in_collision(q)
    held = checker._tables.check
    assert held is not first
    checker.remove_object("box")
    checker.add_box("box", (0.04, 0.04, 0.04), np.eye(4))
    checker.in_collision(q)
    assert checker._tables.check is first
    checker.attach("box", "gripper_base", [("box", (0.04, 0.04, 0.04), np.eye(4))])
    checker.in_collision(q)
    assert checker._tables.check is held
    for i in range(3 * module._MAX_PAIR_SETS):
        checker.add_box(f"extra{i}", (0.01, 0.01, 0.01), np.eye(4))
        checker.in_collision(q)
        checker.remove_object(f"extra{i}")
        assert len(checker._checks) <= module._MAX_PAIR_SETS
    assert len(checker._checks) == module._MAX_PAIR_SETS


def test_batched_motion_validator_checks_what_ompl_checks():
    """On random joint lines through thin walls (thinner than some lines' steps), OMPL's
    DiscreteMotionValidator (one callback per state) and free_motion's batched one give the
    same answer for every motion, and the batched one looks at the same states."""
    from ompl import base as ob
    from lfd_task_planner.task import free_motion

    dof = 6
    walls = [(0, 0.5), (2, -0.5), (4, 1.0)]     # (joint, value): thin walls, half of them open

    def valid_batch(qs):
        qs = np.asarray(qs)
        bad = np.zeros(len(qs), bool)
        for j, c in walls:
            bad |= (np.abs(qs[:, j] - c) < 0.05) & (qs[:, (j + 1) % dof] > 0.0)
        return ~bad

    def valid(q):
        return bool(valid_batch(np.asarray(q)[None])[0])

    answers = []
    for use_batch in (False, True):
        space = ob.RealVectorStateSpace(dof)
        bounds = ob.RealVectorBounds(dof)
        bounds.setLow(-3.0)
        bounds.setHigh(3.0)
        space.setBounds(bounds)
        si = ob.SpaceInformation(space)
        seen = []

        def checker(s, seen=seen):
            q = np.array([s[i] for i in range(dof)])
            seen.append(q)
            return valid(q)

        si.setStateValidityChecker(ob.StateValidityCheckerFn(checker) if hasattr(ob, "StateValidityCheckerFn")
                                   else checker)
        si.setStateValidityCheckingResolution(0.002)      # about 100 states a line
        if use_batch:
            def batch(qs, seen=seen):
                seen.extend(np.asarray(qs))
                return valid_batch(qs)
            validator = free_motion._motion_validator(si, space, dof, batch)
            si.setMotionValidator(validator)
        si.setup()
        lines = np.random.default_rng(5)
        out, states = [], []
        for _ in range(200):
            a, b = space.allocState(), space.allocState()
            qa = lines.uniform(-3.0, 3.0, dof)
            while not valid(qa):
                qa = lines.uniform(-3.0, 3.0, dof)
            qb = qa + lines.normal(0.0, 1.0, dof)
            for i in range(dof):
                a[i], b[i] = float(qa[i]), float(qb[i])
            del seen[:]
            out.append(bool(si.checkMotion(a, b)))
            states.append({tuple(np.round(q, 12)) for q in seen})
        answers.append((out, states))
    (plain, plain_states), (batched, batched_states) = answers
    assert plain == batched
    assert 20 < sum(plain) < 180
    for ok, s_plain, s_batched in zip(plain, plain_states, batched_states):
        if ok:                       # every state checked (a refusal may stop at any one)
            assert s_plain == s_batched


def _use_case():
    from lfd_demo import usecase
    from lfd_task_planner import mtdf
    objects, origin = usecase.workcell()
    task = mtdf.parse((REPO / "tests/data/usecase_task.mtdf.yaml").read_text(), set(objects))
    return objects, origin, task


def test_repeated_plans_make_no_new_fcl_objects(monkeypatch):
    """python-fcl leaks with every CollisionObject it makes (issue 24.4: 11 KB a plan): once
    a planner has planned a scene, planning it again makes none (scene, attach and detach,
    distances and place checks reuse theirs)."""
    import fcl
    from lfd_demo import usecase
    planner = usecase.planner("gp8")
    objects, origin, task = _use_case()
    for _ in range(2):
        assert planner.plan(task, objects, origin, {}, budget=30).code == 1
    made = []
    real = fcl.CollisionObject

    def counting(*args, **kwargs):
        made.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(fcl, "CollisionObject", counting)
    for _ in range(2):
        assert planner.plan(task, objects, origin, {}, budget=30).code == 1
    assert made == []
    from lfd_task_planner.collision import geometry_distance, make_geometry
    far = np.eye(4)
    far[0, 3] = 1.0
    assert abs(geometry_distance(make_geometry("box", (0.1, 0.2, 0.3)), np.eye(4),
                                 make_geometry("box", (0.1, 0.2, 0.3)), far) - 0.9) < 1e-6
    made.clear()
    geometry_distance(make_geometry("box", (0.1, 0.2, 0.3)), np.eye(4), make_geometry("box", (0.1, 0.2, 0.3)), far)
    assert made == []


@pytest.mark.parametrize("name", ["gp8", "irb1600"])
def test_warm_up_plans_its_own_task_and_changes_no_answer(name):
    """warm_up plans a synthetic pick and place of the cell; the use case then plans as on a
    planner that was not warmed up (same code, message, keyframe segments)."""
    from lfd_demo import usecase
    from lfd_task_planner.task.warm_up import warm_up
    warmed, cold = usecase.planner(name), usecase.planner(name)
    report = warm_up(warmed)
    assert report.planned, report.note
    objects, origin, task = _use_case()
    a = warmed.plan(task, objects, origin, {}, budget=30)
    b = cold.plan(task, objects, origin, {}, budget=30)
    assert (a.code, a.message) == (b.code, b.message) == (1, "planned 8 keyframes")
    assert [(s.keyframe_index, s.stage) for s in a.trajectory.segments] == \
        [(s.keyframe_index, s.stage) for s in b.trajectory.segments]
    np.testing.assert_allclose(a.trajectory.positions[-1], b.trajectory.positions[-1], atol=1e-9)


def test_straight_lines_checked_at_once_fail_where_one_by_one_does():
    """A straight line whose accept has a batch form answers and reports exactly as one
    checked configuration by configuration: lines from the use case's grasp poses down
    into the table and boxes (refused), out of reach (unreachable) and free ones."""
    from lfd_demo import usecase
    from lfd_task_planner.task.cartesian import straight_line
    planner = usecase.planner("gp8")
    objects, _, _ = _use_case()
    planner.checker.set_world(objects)
    valid = planner._valid(planner._open())
    assert hasattr(valid, "batch")

    def one_by_one(q):
        return valid(q)

    rng = np.random.default_rng(11)
    lo, hi = planner.arm.chain.lower, planner.arm.chain.upper
    kinds = set()
    for _ in range(60):
        q = rng.uniform(lo * 0.6, hi * 0.6)
        if not valid(q):
            continue
        target = planner.arm.fk(q, planner.tcp).copy()
        target[:3, 3] += rng.normal(0.0, 0.25, 3)
        a, b = {}, {}
        pa = straight_line(planner.arm, q, target, planner.tcp, accept=valid, report=a)
        pb = straight_line(planner.arm, q, target, planner.tcp, accept=one_by_one, report=b)
        assert (pa is None) == (pb is None)
        if pa is None:
            assert a["why"] == b["why"] and a["distance"] == b["distance"]
            np.testing.assert_array_equal(a["q"], b["q"])
            kinds.add(a["why"])
        else:
            np.testing.assert_array_equal(pa, pb)
            kinds.add("free")
    assert {"refused", "free"} <= kinds, kinds
