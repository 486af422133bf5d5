"""The use case written with rule descriptors (tests/data/usecase_rules_v2.mtdf.yaml: each box
found by type and colour) planned in 10 shuffled scenes on both cells: the boxes at one
another's spots under other ids, each rule matched to the box of its colour, the plan saying
which; an ambiguous rule and one matching nothing are refused naming the candidates."""
import dataclasses
import random
from pathlib import Path

import numpy as np
import pytest

from lfd_demo import usecase
from lfd_task_planner import mtdf
from lfd_task_planner.task import PlannerConfig

DATA = Path(__file__).resolve().parent / "data"
TASK = (DATA / "usecase_rules_v2.mtdf.yaml").read_text()
BOXES = ("blue_box", "yellow_box", "red_box", "green_box")


@pytest.fixture(scope="module", params=usecase.CELLS)
def planner(request):
    return usecase.planner(request.param, PlannerConfig())


def shuffled(seed):
    """The use-case scene with the boxes' spots permuted (each box keeps its height and
    orientation) and every box under a new id."""
    objects, origin = usecase.workcell()
    rng = random.Random(seed)
    spots = [objects[b].pose[:2, 3].copy() for b in BOXES]
    order = list(range(4))
    while order == list(range(4)):
        rng.shuffle(order)
    out, truth = {"table": objects["table"]}, {}
    for i, b in enumerate(BOXES):
        pose = objects[b].pose.copy()
        pose[:2, 3] = spots[order[i]]
        new_id = f"part_{rng.randrange(1000, 9999)}_{i}"
        out[new_id] = dataclasses.replace(objects[b], id=new_id, pose=pose)
        truth[b.split("_")[0]] = new_id
    return out, origin, truth


@pytest.mark.parametrize("seed", range(10))
def test_each_rule_finds_the_box_of_its_colour_wherever_it_stands(planner, seed):
    objects, origin, truth = shuffled(seed)
    task = mtdf.parse(TASK, set(objects))
    r = planner.plan(task, objects, origin, {}, budget=30.0)
    assert r.code == 1, r.message
    for colour, oid in truth.items():
        assert f"the_{colour}_box -> {oid}" in r.matches
        assert objects[oid].color == colour
    # the plan moves the boxes in the task's order: blue, yellow, red, green
    picked = [e[2] for e in r.events if e[1] == "attach"]
    assert picked == [truth[c] for c in ("blue", "yellow", "red", "green")]


def test_an_ambiguous_rule_and_one_matching_nothing_are_refused_by_name(planner):
    objects, origin = usecase.workcell()
    twin = dataclasses.replace(objects["blue_box"], id="another_red", color="red")
    twin.pose = twin.pose.copy()
    twin.pose[:2, 3] = [0.55, 0.30]
    objects = dict(objects, another_red=twin)
    task = mtdf.parse(TASK, set(objects))
    r = planner.plan(task, objects, origin, {}, budget=10.0)
    assert r.code != 1
    assert "the_red_box" in r.message and "another_red" in r.message and "red_box" in r.message
    assert r.message.startswith("keyframe 4: "), r.message        # the first keyframe using that rule
    objects, origin = usecase.workcell()
    del objects["green_box"]
    r = planner.plan(mtdf.parse(TASK, set(objects)), objects, origin, {}, budget=10.0)
    assert r.code != 1 and "the_green_box" in r.message and "matches no object" in r.message, r.message
    assert r.failed_keyframe == 6
