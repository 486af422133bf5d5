"""compare_robots when the placement SEARCH runs out of time (issue 23.2, the UR5's case at
its default 5 s per placement): the failure message is whole (every cause a whole planner
message, no word cut off), gives the budget each placement had and names --budget; when
the search itself stops at its own time limit it names --search-budget. Following the
named fix makes the command succeed. The GP8 of robots/ with a budget far too short stands
in for the slow arm (no ../shared needed); no ROS master."""
import re
import shlex
import subprocess
import time
from pathlib import Path

from lfd_demo import usecase
from lfd_task_planner import mtdf
from lfd_task_planner.task import workcell_placement as wp

REPO = Path(__file__).resolve().parents[1]
TASK = REPO / "tests/data/usecase_task.mtdf.yaml"
SCENE = REPO / "src/lfd_scene_sync/scenes/usecase_workcell.yaml"
CMD = ["rosrun", "lfd_demo", "compare_robots", "--cells", "gp8", "--task", str(TASK), "--scene", str(SCENE)]


def run(args):
    return subprocess.run(CMD + args, capture_output=True, text=True, timeout=600)


def fails_line(proc):
    assert "Traceback" not in proc.stderr, proc.stderr
    return next(l for l in proc.stdout.splitlines() if l.startswith("[compare] gp8: fails: "))


def assert_whole(line):
    """Brackets balanced, the message ends on its closing bracket."""
    assert line.count("(") == line.count(")") and line.endswith(")"), line


def test_search_out_of_time_names_the_budget_and_the_fix_works():
    proc = run(["--budget", "0.01"])                    # the search, as compare_robots runs by default
    assert proc.returncode == 1, proc.stdout + proc.stderr
    line = fails_line(proc)
    assert_whole(line)
    assert "no placement of the task within +-0.30 m" in line
    # each cause counted is a whole planner message: "N x keyframe K: planning budget exhausted"
    causes = line.split(" plans: ", 1)[1].split(" (planning budget")[0].split("; ")[1:]
    assert causes and all(re.fullmatch(r"\d+ x keyframe \d+: planning budget exhausted", c) for c in causes), causes
    assert "(planning budget 0.01 s per placement: give more with --budget, e.g. --budget 20)" in line
    fix = re.search(r"e\.g\. (--budget \S+?)\)", line).group(1)
    fixed = run(shlex.split(fix))
    assert fixed.returncode == 0, fixed.stdout + fixed.stderr
    assert "[compare] gp8: plans, cycle" in fixed.stdout


def test_search_stopped_at_its_own_limit_names_search_budget_and_the_fix_works():
    proc = run(["--search-budget", "0.001"])            # over before the first placement is planned
    assert proc.returncode == 1, proc.stdout + proc.stderr
    line = fails_line(proc)
    assert_whole(line)
    assert "the search stopped at its time limit with 25 placements untried" in line, line
    assert "--budget" not in line.replace("--search-budget", "")   # no placement ran out of time
    assert "(search budget 0.001 s: give more with --search-budget, e.g. --search-budget 600)" in line, line
    fix = re.search(r"e\.g\. (--search-budget \S+?)\)", line).group(1)
    fixed = run(shlex.split(fix))
    assert fixed.returncode == 0, fixed.stdout + fixed.stderr
    assert "[compare] gp8: plans, cycle" in fixed.stdout
    bad = run(["--search-budget", "0"])
    assert bad.returncode == 2 and "--search-budget must be positive" in bad.stderr, bad.stderr


def test_search_reports_what_stopped_it():
    planner = usecase.planner("gp8")
    objects, origin = usecase.workcell()
    task = mtdf.parse(TASK.read_text(), scene_objects=set(objects))
    late = wp.search(planner, task, objects, origin, span=0.15, step=0.15, deadline=time.perf_counter() - 1.0)
    assert late.best is None and late.tried == [] and late.stopped == "deadline" and late.untried == 9
    assert late.message.endswith("; the search stopped at its time limit with 9 placements untried"), late.message
    capped = wp.search(planner, task, objects, origin, span=0.15, step=0.15, refine=False, max_plans=1)
    assert capped.stopped == "max_plans" and len([c for c in capped.tried if c.result is not None]) == 1
    assert capped.message.endswith(f"at its limit of 1 planned placements with {capped.untried} placements untried")
    whole = wp.search(planner, task, objects, origin, span=0.0, step=0.15)
    assert whole.stopped == "" and whole.untried == 0 and "untried" not in whole.message


def test_causes_are_never_cut_mid_word():
    long_why = ("no collision-free path from the approach to the grasp of the object within the joint limits "
                "of the arm and the fingers at their widest opening")
    assert len(long_why) > 120
    msg = f"keyframe 3 (pick 'green_box'): {long_why} (all 12 grasp candidates failed); regrasp: no set-down spot"
    assert wp._cause(msg) == long_why
    assert wp._cause("keyframe 2: planning budget exhausted") == "keyframe 2: planning budget exhausted"
