"""Native robot programs exported from the use-case plan (issue 15), checked by reading them back.

For both cells (gp8, irb1600) the use case is planned, reduced once and written in all four
formats; tests/export_readers.py (written apart from the exporter) parses each program with
its own grammar rules. The tests then check, from the parsed text only: the joint targets
(converted back to radians) are points of the verified trajectory in order, the gripper
actions are those of the plan in order at stops, the speeds keep the planned times, and the
joint-linear path between the targets (with every blended corner's region) passes the
planner's own collision replay with the objects moving as the task moves them. Further: the
demo report's YAML gives the same program, a reduction that would cut through an obstacle is
refined (and refused where the plan itself is blocked), missing settings are refused with
the reason, and the node works without a master.
"""
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

import export_readers as readers
from lfd_demo import report, usecase
from lfd_task_planner.task import PlannerConfig
from lfd_task_planner import mtdf
from lfd_task_planner.export import ExportError, export_program, load_plan, reduce, write_program
from lfd_task_planner.export.plan_input import cell_from_planner
from lfd_task_planner.task import WorldObject
from lfd_task_planner.task.trajectory import Segment, Trajectory
from lfd_task_planner.transforms import pose_to_matrix

REPO = Path(__file__).resolve().parents[1]
TASK_TEXT = (REPO / "tests/data/usecase_task.mtdf.yaml").read_text()
FORMATS = ("rapid", "inform", "krl", "tp")
SUFFIX = {"rapid": ".mod", "inform": ".JBI", "krl": ".src", "tp": ".ls"}
# an IRB 1600 has no Yaskawa pulse ratios (its export.yaml refuses INFORM); to read an INFORM
# job of that cell too, these test values stand in (test data, not a controller's)
TEST_PULSES = [1200.0, 1100.0, 1000.0, 700.0, 650.0, 400.0]


def settings(cell):
    """The cell's export.yaml as the test reads it (yaml only, not the exporter's reader)."""
    return yaml.safe_load((REPO / f"robots/{cell}/config/export.yaml").read_text())


@pytest.fixture(scope="module", params=usecase.CELLS)
def exported(request, tmp_path_factory):
    cell = request.param
    planner = usecase.planner(cell)
    objects, origin = usecase.workcell()
    task = mtdf.parse(TASK_TEXT, scene_objects=set(objects))
    result = planner.plan(task, objects, origin, {j: 0.0 for j in planner.model.joint_names}, budget=30.0)
    assert result.code == 1, result.message
    raw = settings(cell)
    if "pulses_per_degree" not in raw.get("inform", {}):
        raw.setdefault("inform", {})["pulses_per_degree"] = TEST_PULSES
    ecell = cell_from_planner(planner, cell, raw)
    red = reduce(load_plan(result), ecell, objects)
    out = tmp_path_factory.mktemp(f"programs_{cell}")
    files = {fmt: write_program(red, ecell, fmt, out / f"{cell}{SUFFIX[fmt]}") for fmt in FORMATS}
    targets = [(kf.object, origin @ pose_to_matrix(kf.position, kf.orientation)) for kf in task.keyframes[1::2]]
    return dict(cell=cell, planner=planner, objects=objects, result=result, reduction=red, files=files,
                raw=raw, out=out, targets=targets)


def parse(exported, fmt):
    """The program of format fmt read back, with the reader's unit conversion."""
    raw, cell, out = exported["raw"], exported["cell"], exported["out"]
    close, opened = raw["gripper"]["close"], raw["gripper"]["open"]
    numbers = sorted(set(close) | set(opened))
    if fmt == "rapid":
        signals = {raw["rapid"]["signals"][n]: n for n in numbers}
        return readers.read_rapid((out / f"{cell}.mod").read_text(), signals)
    if fmt == "inform":
        ppr = [math.degrees(1.0) * p for p in raw["inform"]["pulses_per_degree"]]
        return readers.read_inform((out / f"{cell}.JBI").read_bytes().decode("ascii"), ppr)
    if fmt == "krl":
        outs = {raw["krl"].get("outputs", {}).get(n, n): n for n in numbers}
        return readers.read_krl((out / f"{cell}.src").read_text(), (out / f"{cell}.dat").read_text(), cell, outs)
    outs = {raw["tp"].get("outputs", {}).get(n, n): n for n in numbers}
    return readers.read_tp((out / f"{cell}.ls").read_text(), outs)


def resolution(exported, fmt):
    """How far a written joint value may be from the planned one (rad), per axis value."""
    if fmt in ("rapid", "krl"):
        return math.radians(0.5e-4) + 1e-9
    if fmt == "tp":
        return math.radians(0.5e-3) + 1e-9
    return 0.5 / (math.degrees(1.0) * min(abs(p) for p in exported["raw"]["inform"]["pulses_per_degree"])) + 1e-9


def arm_positions(exported):
    planner, traj = exported["planner"], exported["result"].trajectory
    cols = [traj.joint_names.index(j) for j in planner.arm_joints]
    return traj.positions[:, cols], cols


def match_targets(exported, prog, fmt, slack=1.0):
    """Planned point of each target: the targets must be trajectory points, in order (within
    `slack` times the format's rounding: 2 where a value was computed from two written ones)."""
    q, _ = arm_positions(exported)
    tol = slack * resolution(exported, fmt)
    points, k = [], 0
    for i, t in enumerate(prog.targets):
        err = np.abs(q[k:] - np.asarray(t.q)).max(axis=1)
        hits = np.flatnonzero(err <= tol)
        assert len(hits), f"{fmt} target {i} is no point of the planned trajectory (nearest {err.min():.2e} rad)"
        run = hits[:np.argmax(np.diff(np.r_[hits, hits[-1] + 2]) > 1) + 1]   # the first run of close points
        k = k + int(run[np.argmin(err[run])])                                # (the arm slows down to a stop)
        points.append(k)
        k += 1
    return points


def gripper_actions(exported, prog):
    """(action, index of the step) of each output switching, named by the cell's settings."""
    raw = exported["raw"]
    out = []
    for i, step in enumerate(prog.steps):
        if step[0] != "outputs":
            continue
        states = step[1]
        if states == raw["gripper"]["close"]:
            out.append(("close", i))
        elif states == raw["gripper"]["open"]:
            out.append(("open", i))
        else:
            pytest.fail(f"outputs {states} are neither the cell's close nor its open")
        assert step[2] is not None and step[2] >= raw["gripper"]["settle_s"] - 1e-9, "no settle wait"
    return out


@pytest.mark.parametrize("fmt", FORMATS)
def test_program_reads_back_onto_the_verified_trajectory(exported, fmt):
    prog = parse(exported, fmt)
    traj = exported["result"].trajectory
    points = match_targets(exported, prog, fmt)
    q, _ = arm_positions(exported)
    assert points[0] == 0 and points[-1] == len(traj) - 1, "starts at the plan's start, ends at its end"
    assert 2 <= len(prog.targets) <= 40, f"{len(prog.targets)} moves from {len(traj)} points"
    assert prog.targets[0].stop and prog.targets[-1].stop
    # the header names the joint convention: the shipped cells' controllers count as the URDF does
    assert "controller axes = URDF joints" in " ".join(prog.header), prog.header
    # the gripper actions of the plan, in order, each at a stop at its planned configuration
    plan_actions = [(("close" if s.stage.removeprefix("regrasp_") == "close" else "open"), s)
                    for s in traj.segments if s.stage.removeprefix("regrasp_") in ("open", "close", "release")]
    actions = gripper_actions(exported, prog)
    assert [a for a, _ in actions] == [a for a, _ in plan_actions]
    for (action, i), (_, seg) in zip(actions, plan_actions):
        kind, move = prog.steps[i - 1]
        assert kind == "move", f"{fmt}: the {action} at step {i} does not follow a move"
        assert prog.targets[move].stop, f"{fmt}: the move before the {action} of '{seg.object_id}' is blended"
        at = np.abs(np.asarray(prog.targets[move].q) - q[seg.last_point]).max()
        assert at <= resolution(exported, fmt), f"{fmt}: the {action} of '{seg.object_id}' is {at:.2e} rad " \
            f"from where the plan has it"
    # the speeds keep (at least) the planned time of each move
    vmax = np.array([exported["planner"].model.joints[j].velocity for j in exported["planner"].arm_joints])
    for i in range(1, len(prog.targets)):
        a, b = points[i - 1], points[i]
        while a + 1 < b and np.abs(q[a + 1] - q[a]).max() < 1e-12:
            a += 1                      # the arm stood there while the gripper acted: the move starts after
        dt = traj.times[b] - traj.times[a]
        t = prog.targets[i]
        if t.time is not None:
            assert abs(t.time - dt) < 1e-3
        else:
            # a target within the format's rounding of two planned points (the arm creeping to a
            # stop) may belong to either: one sample period of doubt at each end
            period = float(np.median(np.diff(traj.times)))
            need = 100.0 * float(np.max(np.abs(q[b] - q[a]) / ((dt + 2 * period) * vmax)))
            assert need - 1e-6 <= t.speed <= 100.0, f"{fmt} move {i}: {t.speed} % for a needed {need:.2f} %"


def dense_replay(exported, prog, fmt, objects=None, slack=1.0):
    """The program as the controller moves it: joint lines between the parsed targets (in
    small steps), the planned gripper stages at its actions, and an excursion through the
    region each blended corner may cut; replayed by the planner's verification."""
    planner, traj = exported["planner"], exported["result"].trajectory
    names = traj.joint_names
    _, cols = arm_positions(exported)
    points = match_targets(exported, prog, fmt, slack)
    grip = [s for s in traj.segments if s.stage.removeprefix("regrasp_") in ("open", "close", "release")]
    full = [traj.positions[0].copy()]
    segs, events = [], []

    def add(configs, seg_like, stage=None):
        first = len(full)
        full.extend(configs)
        segs.append(Segment(seg_like.keyframe_index, seg_like.keyframe_type, seg_like.object_id,
                            stage or seg_like.stage, first, len(full) - 1))

    def line(qa, qb, step=0.002):
        n = max(1, int(math.ceil(np.abs(qb - qa).max() / step)))
        return [qa + (qb - qa) * s for s in np.linspace(0, 1, n + 1)[1:]]

    def stage_of(point):
        return next(s for s in traj.segments if s.first_point <= max(point, 1) <= s.last_point)

    g = 0
    targets = [np.asarray(t.q) for t in prog.targets]
    for i, step in enumerate(prog.steps):
        if step[0] == "move":
            k = step[1]
            here = full[-1].copy()
            there = here.copy()
            there[cols] = targets[k]
            if k > 0:
                add(line(here, there), stage_of(points[k]))
            if 0 < k < len(targets) - 1 and not prog.targets[k].stop:
                # the corner region: v + a (m1 - v) + b (m2 - v), a, b in [0, 1], rastered
                v = targets[k]
                m1, m2 = (targets[k - 1] + v) / 2, (targets[k + 1] + v) / 2
                rows = max(2, int(math.ceil(np.abs(m1 - v).max() / 0.004)) + 1)
                seg = stage_of(points[k] + 1)
                strict = "transport" if seg.stage in ("lift", "place") else seg.stage
                pos = there.copy()
                for r, a in enumerate(np.linspace(0, 1, rows)):
                    ends = [v + a * (m1 - v), v + a * (m1 - v) + (m2 - v)]
                    for e in (ends if r % 2 == 0 else ends[::-1]):
                        nxt = pos.copy()
                        nxt[cols] = e
                        add(line(pos, nxt), seg, strict)
                        pos = nxt
                add(line(pos, there), seg, strict)
        else:
            seg = grip[g]
            g += 1
            pts = traj.positions[seg.first_point:seg.last_point + 1].copy()
            pts[:, cols] = full[-1][cols]          # the arm stands where the program stopped it
            add(list(pts), seg)
            kind = seg.stage.removeprefix("regrasp_")
            if kind in ("close", "release"):
                events.append((len(full) - 1, "attach" if kind == "close" else "detach", seg.object_id,
                               planner.attach_link))
    q = np.array(full)
    vmax = np.array([planner.model.joints[j].velocity for j in names])
    dt = np.maximum(np.max(np.abs(np.diff(q, axis=0)) / vmax, axis=1) * 1.2, 1e-4)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    dense = Trajectory(names, t, q, np.zeros_like(q), np.zeros_like(q), segs)
    places = exported["targets"]
    return planner.verify(dense, events, objects or exported["objects"], places), dense


@pytest.mark.parametrize("fmt", FORMATS)
def test_program_path_passes_the_collision_replay(exported, fmt):
    prog = parse(exported, fmt)
    problems, dense = dense_replay(exported, prog, fmt)
    assert problems == [], problems
    assert len(dense) > 10 * len(prog.targets)


def test_reduction_figures(exported):
    st = exported["reduction"].stats
    assert st.verified
    assert st.moves == len(exported["reduction"].moves) and st.moves <= 40
    assert st.gripper_actions == 12                        # 4 picks: open, close; 4 places: release
    assert st.max_deviation_m < 0.002                      # joint lines stay on the planned TCP path
    assert st.clearance_m >= st.planned_clearance_m - 0.001 - 1e-9
    print(f"\n{exported['cell']}: {st.moves} moves ({st.blended} blended), {st.gripper_actions} gripper actions, "
          f"{st.planned_points} planned points; deviation {st.max_deviation_m * 1000:.2f} mm / "
          f"{st.max_deviation_rad:.4f} rad, corner regions {st.max_corner_deviation_m * 1000:.1f} mm; clearance "
          f"{st.clearance_m * 1000:.1f} mm (plan {st.planned_clearance_m * 1000:.1f} mm); "
          f"{st.checked_configurations} states in {st.check_seconds:.2f} s")


def test_report_yaml_gives_the_same_program(exported, tmp_path):
    """The demo's planned trajectory YAML (written as the demo writes it) exports the same moves."""
    traj = exported["result"].trajectory
    path = tmp_path / f"{exported['cell']}_planned_trajectory.yaml"
    report.write_yaml(path, {
        "segments": [{"keyframe": s.keyframe_index, "type": s.keyframe_type, "object": s.object_id,
                      "stage": s.stage, "points": [s.first_point, s.last_point]} for s in traj.segments],
        **report.trajectory_dict(traj.joint_names, traj.times, traj.positions, traj.velocities)})
    fmt = "inform" if exported["cell"] == "gp8" else "rapid"
    name = f"{exported['cell']}{'.JBI' if fmt == 'inform' else '.mod'}"       # the demo's file names
    res = export_program(path, exported["cell"], fmt, tmp_path / name, objects=exported["objects"],
                         planner=exported["planner"], config=exported["raw"])
    assert [p.name for p in res.paths] == [name]
    a = [m.q for m in exported["reduction"].moves]
    b = [m.q for m in res.reduction.moves]
    assert len(a) == len(b) and max(np.abs(x - y).max() for x, y in zip(a, b)) < 2e-6   # YAML keeps 6 decimals


@pytest.mark.parametrize("exported", ["irb1600"], indirect=True)
def test_inform_is_refused_without_pulse_ratios(exported, tmp_path):
    planner, objects, result = exported["planner"], exported["objects"], exported["result"]
    with pytest.raises(ExportError, match="pulse ratios.*controller's parameters"):
        export_program(result, "irb1600", "inform", tmp_path / "irb1600.JBI", objects=objects, planner=planner)
    with pytest.raises(ExportError, match="objects are needed"):
        export_program(result, "irb1600", "rapid", tmp_path / "irb1600.mod", planner=planner)
    assert not list(tmp_path.iterdir())


# ------------------------------------------------------------------ a reduction through an obstacle
def _first_pick_and_place(traj):
    """The plan up to the end of its first place (keyframes 0 and 1)."""
    segs = [s for s in traj.segments if s.keyframe_index <= 1]
    end = segs[-1].last_point + 1
    return Trajectory(traj.joint_names, traj.times[:end], traj.positions[:end], traj.velocities[:end],
                      traj.accelerations[:end], segs)


def _detour_plan(exported):
    """The first pick and place of the use case with its transport replaced by a detour over
    a spot, and a box at that spot: the planned (detour) path passes, the straight joint line
    from the start of the transport to its end goes through the box."""
    planner = exported["planner"]
    traj = _first_pick_and_place(exported["result"].trajectory)
    seg = next(s for s in traj.segments if s.stage == "transport")
    a, b = seg.first_point - 1, seg.last_point
    names = traj.joint_names
    _, cols = arm_positions(exported)
    qa, qb = traj.positions[a].copy(), traj.positions[b].copy()
    mid = (qa + qb) / 2
    tcp = planner.tcp
    chord_mid = planner.model.link_transforms(dict(zip(names, mid)))[tcp][:3, 3]
    # raise the middle of the transport: the shoulder and elbow joints, whichever way lifts the TCP
    best = None
    for s2 in (-1, 1):
        for s3 in (-1, 1):
            up = mid.copy()
            up[cols[1]] += s2 * 0.35
            up[cols[2]] += s3 * 0.35
            z = planner.model.link_transforms(dict(zip(names, up)))[tcp][2, 3]
            if best is None or z > best[0]:
                best = (z, up)
    up = best[1]
    new = traj.positions.copy()
    n = b - a
    s = np.linspace(0.0, 1.0, n + 1)
    s = 0.5 - 0.5 * np.cos(np.pi * s)                  # at rest at both ends, as planned
    for i, si in enumerate(s):
        new[a + i] = (qa + (up - qa) * (2 * si)) if si <= 0.5 else (up + (qb - up) * (2 * si - 1))
    # slow the transport down where the longer detour would exceed the joint speed limits
    vmax = np.array([planner.model.joints[j].velocity for j in names])
    dt = np.diff(traj.times[a:b + 1])
    factor = max(1.0, float(np.max(np.abs(np.diff(new[a:b + 1], axis=0)) / dt[:, None] / (0.9 * vmax))))
    times = traj.times.copy()
    times[a:b + 1] = traj.times[a] + (traj.times[a:b + 1] - traj.times[a]) * factor
    times[b + 1:] = traj.times[b + 1:] + (times[b] - traj.times[b])
    vel = np.vstack([np.zeros((1, new.shape[1])), np.diff(new, axis=0) / np.diff(times)[:, None]])
    detour = Trajectory(names, times, new, vel, np.zeros_like(new), list(traj.segments))
    pose = np.eye(4)
    pose[:3, 3] = chord_mid
    wall = WorldObject("obstacle", pose, [("box", (0.06, 0.06, 0.06), np.eye(4))])
    events = [e for e in exported["result"].events if e[0] < len(detour)]
    return detour, wall, seg, up, events


@pytest.mark.parametrize("exported", ["gp8"], indirect=True)
def test_a_reduction_through_an_obstacle_is_refined(exported, tmp_path):
    # the detour is built on a plan of whole straight lines (its transport starts and ends
    # 1 and 5 cm clear of the table and the stack; a shortcut's ends lie 8 mm from them)
    whole = usecase.planner("gp8", PlannerConfig(straight_keep=None))
    objects, origin = usecase.workcell()
    result = whole.plan(mtdf.parse(TASK_TEXT, scene_objects=set(objects)), objects, origin,
                        {j: 0.0 for j in whole.model.joint_names}, budget=30.0)
    assert result.code == 1, result.message
    exported = dict(exported, planner=whole, result=result)
    planner = exported["planner"]
    detour, wall, seg, up, events = _detour_plan(exported)
    objects = dict(exported["objects"], obstacle=wall)
    assert planner.verify(detour, events, objects, exported["targets"][:1]) == [], \
        "the detour itself must pass the planner's verification with the obstacle"
    # only collisions and clearance drive the reduction here: any tolerance would do
    raw = dict(exported["raw"], reduction={"straight_tolerance_m": 1.0, "free_tolerance_m": 1.0})
    free = reduce(load_plan(detour), cell_from_planner(planner, "gp8", raw), exported["objects"])
    blocked = reduce(load_plan(detour), cell_from_planner(planner, "gp8", raw), objects)
    in_stage = [m for m in blocked.moves if m.stage == "transport" and m.keyframe == seg.keyframe_index]
    assert len([m for m in free.moves if m.stage == "transport" and m.keyframe == seg.keyframe_index]) == 1
    assert len(in_stage) >= 2, "the straight line through the obstacle must have been split"
    # the refined program, read back, passes the replay with the obstacle
    write_program(blocked, cell_from_planner(planner, "gp8", raw), "krl", tmp_path / "gp8.src")
    prog = readers.read_krl((tmp_path / "gp8.src").read_text(), (tmp_path / "gp8.dat").read_text(), "gp8",
                            {1: 1, 2: 2})
    ex = dict(exported, result=type(exported["result"])(1, "", detour, events=events),
              targets=exported["targets"][:1])
    problems, _ = dense_replay(ex, prog, "krl", objects)
    assert problems == [], problems
    # and the unrefined line (the vias inside the transport dropped) is what the replay catches
    inner = [i for i, t in enumerate(prog.targets) if any(np.allclose(t.q, m.q, atol=1e-5) for m in in_stage[:-1])]
    assert inner
    cut = readers.Program(prog.name)
    renumber = {}
    for i, t in enumerate(prog.targets):
        if i not in inner:
            renumber[i] = len(cut.targets)
            cut.targets.append(readers.Target(t.q, True, t.speed))
    cut.steps = [("move", renumber[st[1]]) if st[0] == "move" else st for st in prog.steps
                 if st[0] != "move" or st[1] in renumber]
    problems, _ = dense_replay(ex, cut, "krl", objects)
    assert problems and "obstacle" in problems[0], problems


@pytest.mark.parametrize("exported", ["gp8"], indirect=True)
def test_a_plan_blocked_by_an_obstacle_is_refused(exported, tmp_path):
    planner = exported["planner"]
    detour, wall, seg, up, _ = _detour_plan(exported)
    # the box moved onto the detour's top: the planned path itself now goes through it
    pose = np.eye(4)
    pose[:3, 3] = planner.model.link_transforms(dict(zip(detour.joint_names, up)))[planner.tcp][:3, 3]
    objects = dict(exported["objects"], obstacle=WorldObject("obstacle", pose, wall.shapes))
    with pytest.raises(ExportError, match="obstacle"):
        export_program(detour, "gp8", "rapid", tmp_path / "gp8.mod", objects=objects, planner=planner,
                       config=exported["raw"])
    assert not list(tmp_path.iterdir()), "nothing is written when the check fails"


# ------------------------------------------------------------------------------------- node
@pytest.mark.parametrize("exported", ["gp8"], indirect=True)
def test_node_exports_the_report_yaml_without_a_master(exported, tmp_path):
    traj = exported["result"].trajectory
    path = tmp_path / "gp8_planned_trajectory.yaml"
    report.write_yaml(path, {
        "segments": [{"keyframe": s.keyframe_index, "type": s.keyframe_type, "object": s.object_id,
                      "stage": s.stage, "points": [s.first_point, s.last_point]} for s in traj.segments],
        **report.trajectory_dict(traj.joint_names, traj.times, traj.positions, traj.velocities)})
    cmd = ["rosrun", "lfd_task_planner", "export_program", "--cell", "gp8", "--plan", str(path),
               "--format", "inform", "--out", str(tmp_path / "gp8.JBI")]
    env = {k: v for k, v in os.environ.items() if k != "ROS_MASTER_URI"}     # no master anywhere
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert run.returncode == 0, run.stderr
    assert "pulses_example" in run.stderr                  # the example ratios are flagged
    assert "moves" in run.stdout and "wrote" in run.stdout
    raw = settings("gp8")
    prog = readers.read_inform((tmp_path / "gp8.JBI").read_bytes().decode("ascii"),
                               [math.degrees(1.0) * p for p in raw["inform"]["pulses_per_degree"]])
    assert prog.name == "GP8" and len(prog.targets) == exported["reduction"].stats.moves
    refused = subprocess.run(["rosrun", "lfd_task_planner", "export_program", "--cell", "irb1600", "--plan",
                              str(path), "--format", "inform", "--out", str(tmp_path / "irb.JBI")],
                             capture_output=True, text=True, timeout=300, env=env)
    # an ABB cell runs RAPID: INFORM needs --any-vendor, and then the pulse ratios it lacks
    assert refused.returncode == 1 and "runs rapid, not inform" in refused.stderr, refused.stderr
    assert "--any-vendor" in refused.stderr and len(refused.stderr.strip().splitlines()) == 1
    refused = subprocess.run(["rosrun", "lfd_task_planner", "export_program", "--cell", "irb1600", "--plan",
                              str(path), "--format", "inform", "--any-vendor", "--out", str(tmp_path / "irb.JBI")],
                             capture_output=True, text=True, timeout=300, env=env)
    assert refused.returncode == 1 and "pulse ratios" in refused.stderr
    assert not (tmp_path / "irb.JBI").exists()


# ------------------------------------------------------------------- the readers have teeth
MUTATIONS = {
    "rapid": [("MoveAbsJ jt001, v1000", "MoveAbsJ jt999, v1000", "not a declared jointtarget"),
              (", fine, tGripper;", ", z7, tGripper;", "predefined zonedata"),
              ("ENDMODULE", "", "ENDMODULE"),
              ("[9E9,9E9,9E9,9E9,9E9,9E9]]", "[9E9,9E9,9E9,9E9,9E9]]", "jointtarget")],
    "inform": [("///NPOS 25,", "///NPOS 24,", "//INST after"),
               ("MOVJ C00003 VJ=", "MOVJ C00099 VJ=", "not in the position section"),
               ("\r\nEND\r\n", "\r\n", "ends with END"),
               ("//NAME GP8", "//NAME GP8_TOO_LONG", "//NAME")],
    "krl": [("WAIT SEC 0 ;", ";", "advance run stop"),
            ("PTP XP2\n", "PTP XP2 C_PTP\n", "approximated"),
            ("DEF gp8()", "DEF other()", "named like the file"),
            ("$VEL_AXIS[AX]=", "$VEL_AXIS[AX]=10", "1 to 100")],
    "tp": [("LINE_COUNT\t= ", "LINE_COUNT\t= 1", "LINE_COUNT"),
           ("   1:", "   2:", "numbered"),
           ("/END", "", "order"),
           ("J P[3]", "J P[99]", "referenced")],
}


@pytest.mark.parametrize("exported", ["gp8"], indirect=True)
@pytest.mark.parametrize("fmt", FORMATS)
def test_readers_reject_broken_programs(exported, fmt, tmp_path):
    out = exported["out"]
    paths = [out / f"gp8{SUFFIX[fmt]}"] + ([out / "gp8.dat"] if fmt == "krl" else [])
    original = {p: p.read_bytes().decode("ascii") for p in paths}
    try:
        parse(exported, fmt)                                  # the written program is accepted
        for old, new, why in MUTATIONS[fmt]:
            done = False
            for p, text in original.items():
                if old in text:
                    p.write_bytes(text.replace(old, new, 1).encode("ascii"))
                    done = True
                    break
            assert done, f"mutation {old!r} does not apply"
            with pytest.raises(readers.GrammarError, match=why):
                parse(exported, fmt)
            for p, text in original.items():
                p.write_bytes(text.encode("ascii"))
    finally:
        for p, text in original.items():
            p.write_bytes(text.encode("ascii"))


def test_settings_errors_name_the_key():
    from lfd_task_planner.export import ExportConfigError
    from lfd_task_planner.export.config import parse as parse_settings
    with pytest.raises(ExportConfigError, match="rapid.zone"):
        parse_settings({"rapid": {"zone": "z7"}})
    with pytest.raises(ExportConfigError, match="unknown key"):
        parse_settings({"gripper": {"settle": 1}})
    with pytest.raises(ExportConfigError, match="inform.pulses_per_degree"):
        parse_settings({"inform": {"pulses_per_degree": [1, 0, 1, 1, 1, 1]}})
    with pytest.raises(ExportConfigError, match="tp.name"):
        parse_settings({"tp": {"name": "TOO_LONG_NAME"}})
    for cell in usecase.CELLS:                                # the shipped settings are valid
        from lfd_task_planner.export.config import load
        assert load(REPO / f"robots/{cell}/config/export.yaml").gripper.settle_s > 0


# ------------------------------------------------------- vendor joint conventions (issue 20, item 1)
# Cells generated from ../shared: the LR Mate 200iC (fanuc_driver J23_factor 1: the controller's
# J3 = J3_urdf - J2_urdf) and the IRB 2400 (abb_driver J23_coupled: J3 = J3_urdf + J2_urdf).
# The program's joint values are the controller's; the URDF's are recovered here by the
# vendor's rule written out (not by the exporter's code), and separately through the cell's
# controller.yaml with lfd_task_planner.description.joint_convention, whose FK must equal the
# plan's.
SHARED_RI = REPO.parent / "shared" / "ros-industrial"
COUPLED = {"lrmate": ("fanuc_lrmate200ic_support/urdf/lrmate200ic.xacro", -1.0, "J3 = J3_urdf - 1*J2_urdf"),
           "irb2400": ("abb_irb2400_support/urdf/irb2400.urdf", +1.0, "J3 = J3_urdf + 1*J2_urdf")}


@pytest.fixture(scope="module", params=list(COUPLED))
def coupled(request, tmp_path_factory):
    if not SHARED_RI.is_dir():
        pytest.skip("../shared is absent")
    from lfd_task_planner.description import cell as cells
    from lfd_task_planner.description.cell_generator import write_cell
    from lfd_task_planner.export import load_cell
    name = request.param
    saved = os.environ.get("ROS_PACKAGE_PATH", "")
    os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join(p for p in (saved, str(SHARED_RI)) if p)
    try:
        folder = tmp_path_factory.mktemp(f"cell_{name}") / name
        write_cell(SHARED_RI / COUPLED[name][0], name, folder)
        raw = settings("gp8")                        # the use-case gripper's outputs, test pulse ratios
        raw["inform"]["pulses_per_degree"] = TEST_PULSES
        ecell, planner = load_cell(folder, raw)
        robot, _ = cells.locate(folder).load()
        objects, origin = usecase.workcell()
        task = mtdf.parse(TASK_TEXT, scene_objects=set(objects))
        result = planner.plan(task, objects, origin, cells.default_start(robot), budget=30.0)
        assert result.code == 1, result.message
        red = reduce(load_plan(result), ecell, objects)
        out = tmp_path_factory.mktemp(f"programs_{name}")
        files = {fmt: write_program(red, ecell, fmt, out / f"{name}{SUFFIX[fmt]}") for fmt in FORMATS}
        targets = [(kf.object, origin @ pose_to_matrix(kf.position, kf.orientation)) for kf in task.keyframes[1::2]]
        yield dict(cell=name, planner=planner, objects=objects, result=result, reduction=red, files=files, raw=raw,
                   out=out, targets=targets, folder=folder, ecell=ecell)
    finally:
        os.environ["ROS_PACKAGE_PATH"] = saved


def _urdf_by_vendor_rule(cell, ctrl):
    """URDF joint values of the controller's: J3_urdf = J3 - factor * J2 (factor -1 Fanuc, +1 ABB)."""
    q = np.array(ctrl, float)
    q[:, 2] = q[:, 2] - COUPLED[cell][1] * q[:, 1]
    return q


def _as_urdf(prog, q):
    import copy
    out = copy.deepcopy(prog)
    for t, v in zip(out.targets, q):
        t.q = list(v)
    return out


@pytest.mark.parametrize("fmt", FORMATS)
def test_coupled_programs_write_the_controllers_joint_values(coupled, fmt):
    cell, planner = coupled["cell"], coupled["planner"]
    prog = parse(coupled, fmt)
    assert COUPLED[cell][2] in " ".join(prog.header), f"{fmt}: the header does not name the convention"
    ctrl = np.array([t.q for t in prog.targets])
    points = match_targets(coupled, _as_urdf(prog, _urdf_by_vendor_rule(cell, ctrl)), fmt, slack=2.0)
    q, _ = arm_positions(coupled)
    plan = q[points]
    assert points[0] == 0 and points[-1] == len(q) - 1
    # in the program's units (degrees): J3 = J3_urdf - J2_urdf (Fanuc), J3_urdf + J2_urdf (ABB)
    tol = 2 * math.degrees(resolution(coupled, fmt))
    deg, plan_deg = np.degrees(ctrl), np.degrees(plan)
    assert np.abs(deg[:, 2] - (plan_deg[:, 2] + COUPLED[cell][1] * plan_deg[:, 1])).max() <= tol
    others = [0, 1, 3, 4, 5]
    assert np.abs(deg[:, others] - plan_deg[:, others]).max() <= tol / 2
    assert np.abs(plan_deg[:, 1]).max() > 10.0, "J2 moves: the coupling changes J3 by degrees"
    # FK of the cell's convention (controller.yaml) applied back equals the plan's FK; the raw
    # controller values taken as URDF values would put the TCP elsewhere
    from lfd_task_planner.description.joint_convention import load as load_convention
    conv = load_convention(coupled["folder"] / "config/controller.yaml")
    back = conv.from_controller(ctrl)

    def tcp(qs):
        return np.array([planner.model.link_transforms(dict(zip(planner.arm_joints, x)))[planner.tcp] for x in qs])
    want, got, raw = tcp(plan), tcp(back), tcp(ctrl)
    assert np.abs(got[:, :3, 3] - want[:, :3, 3]).max() < 1e-4
    assert np.abs(got[:, :3, :3] - want[:, :3, :3]).max() < 1e-4
    assert np.linalg.norm(raw[:, :3, 3] - want[:, :3, 3], axis=1).max() > 0.05
    # speeds: the share of the controller's axis speeds keeps the planned time
    traj = coupled["result"].trajectory
    vmax = np.array([planner.model.joints[j].velocity for j in planner.arm_joints])
    period = float(np.median(np.diff(traj.times)))
    for i in range(1, len(prog.targets)):
        a, b = points[i - 1], points[i]
        while a + 1 < b and np.abs(q[a + 1] - q[a]).max() < 1e-12:
            a += 1
        dt = traj.times[b] - traj.times[a]
        t = prog.targets[i]
        if t.time is not None:
            assert abs(t.time - dt) < 1e-3
        else:
            need = 100.0 * float(np.max(np.abs(ctrl[i] - ctrl[i - 1]) / ((dt + 2 * period) * vmax)))
            assert need - 1e-3 <= t.speed <= 100.0, f"{fmt} move {i}: {t.speed} % for a needed {need:.2f} %"


@pytest.mark.parametrize("fmt", FORMATS)
def test_coupled_program_path_passes_the_collision_replay(coupled, fmt):
    prog = parse(coupled, fmt)
    urdf = _as_urdf(prog, _urdf_by_vendor_rule(coupled["cell"], [t.q for t in prog.targets]))
    problems, _ = dense_replay(coupled, urdf, fmt, slack=2.0)
    assert problems == [], problems


@pytest.mark.parametrize("coupled", ["lrmate"], indirect=True)
def test_export_program_node_reads_the_cells_convention(coupled, tmp_path):
    """The node on a generated cell folder: the convention comes from its controller.yaml."""
    traj = coupled["result"].trajectory
    path = tmp_path / "lrmate_planned_trajectory.yaml"
    report.write_yaml(path, {
        "segments": [{"keyframe": s.keyframe_index, "type": s.keyframe_type, "object": s.object_id,
                      "stage": s.stage, "points": [s.first_point, s.last_point]} for s in traj.segments],
        **report.trajectory_dict(traj.joint_names, traj.times, traj.positions, traj.velocities)})
    config = tmp_path / "export.yaml"
    config.write_text(yaml.safe_dump(settings("gp8")))
    env = {k: v for k, v in os.environ.items() if k != "ROS_MASTER_URI"}
    env["ROS_PACKAGE_PATH"] = os.pathsep.join(p for p in (env.get("ROS_PACKAGE_PATH", ""), str(SHARED_RI)) if p)
    run = subprocess.run(["rosrun", "lfd_task_planner", "export_program", "--cell", str(coupled["folder"]),
                          "--plan", str(path), "--format", "tp", "--out", str(tmp_path / "lrmate.ls"),
                          "--config", str(config)], capture_output=True, text=True, timeout=300, env=env)
    assert run.returncode == 0, run.stderr
    assert "joint convention: J3 = J3_urdf - 1*J2_urdf" in run.stdout
    raw = settings("gp8")
    outs = {raw["tp"].get("outputs", {}).get(n, n): n
            for n in sorted(set(raw["gripper"]["close"]) | set(raw["gripper"]["open"]))}
    prog = readers.read_tp((tmp_path / "lrmate.ls").read_text(), outs)
    ctrl = np.array([t.q for t in prog.targets])
    mine = np.array([t.q for t in parse(coupled, "tp").targets])
    assert ctrl.shape == mine.shape and np.abs(ctrl - mine).max() < 1e-9
