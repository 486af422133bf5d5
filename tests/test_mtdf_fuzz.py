"""The MTDF reader under hostile input (Hypothesis, derandomized so CI runs the same
examples each time): documents mutated with their structure in mind, documents built
from generated data, and raw text and bytes. Whatever comes in, `mtdf.parse` returns a Task
or raises MtdfError, within a second, with short messages; and a Task it returns is the
one `yaml.safe_load` reads from the same text. The generators and checks are those of
bench/mtdf_fuzz.py, which runs them for 10,000 inputs."""
import importlib.util
import math
from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings, strategies as st

from lfd_task_planner import mtdf

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("mtdf_fuzz", REPO / "bench/mtdf_fuzz.py")
fuzz = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fuzz)

SETTINGS = dict(derandomize=True, deadline=None, database=None, print_blob=False,
                suppress_health_check=list(HealthCheck))


def assert_safe(text):
    r = fuzz.check(text)
    assert r["outcome"] in ("accepted", "refused"), f"{r['outcome']}: {r['wrong']}"
    assert not r["wrong"], r["wrong"]
    assert r["seconds"] < 1.0, f"{r['seconds']:.2f} s"
    return r


@settings(max_examples=1000, **SETTINGS)
@given(st.randoms(use_true_random=True))
def test_mutated_documents(rng):
    """Valid documents, 1 to 3 structure-aware mutations each (bench/mtdf_fuzz.py MUTATIONS)."""
    _, text = fuzz.generate(rng)
    assert_safe(text)


_scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.integers(min_value=10 ** 300),
                     st.floats(), st.text(max_size=12),
                     st.sampled_from(["pick", "place", "a", "b", "ros", "unity", "1", "<<", "=", "~"]))
_values = st.recursive(_scalars, lambda inner: st.lists(inner, max_size=5) |
                       st.dictionaries(st.sampled_from(fuzz.KEYS) | st.text(max_size=4), inner, max_size=4),
                       max_leaves=12)


@st.composite
def _tasks(draw):
    """A valid task as data (unique objects, each picked then placed, unit quaternions), then
    0 to 2 places in it replaced by anything, written out by yaml.safe_dump in some style."""
    objects = draw(st.lists(st.sampled_from(["a", "b", "c"]) | st.text(min_size=1, max_size=6),
                            min_size=1, max_size=3, unique=True))
    keyframes = []
    for obj in draw(st.lists(st.sampled_from(objects), min_size=1, max_size=3)):
        q = draw(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: sum(v * v for v in q) > 0.01))
        norm = math.sqrt(sum(v * v for v in q))
        keyframes += [{"type": "pick", "object_descriptor": obj},
                      {"type": "place", "object_descriptor": obj, "place_pose": {
                          "position": draw(st.lists(st.floats(-2, 2) | st.integers(-3, 3), min_size=3, max_size=3)),
                          "orientation": [v / norm for v in q]}}]
    data = {"object_descriptors": objects, "keyframes": keyframes}
    for key, good in [("version", st.just(1)), ("frame", st.sampled_from(["ros", "unity"])),
                      ("name", st.text(max_size=20)), ("description", st.text(max_size=20))]:
        if draw(st.booleans()):
            data[key] = draw(good)
    for _ in range(draw(st.integers(0, 2))):
        slots, todo = [], [data]
        while todo:
            c = todo.pop()
            for k in (list(c) if isinstance(c, dict) else range(len(c))):
                slots.append((c, k))
                if isinstance(c[k], (dict, list)):
                    todo.append(c[k])
        c, k = slots[draw(st.integers(0, len(slots) - 1))]
        c[k] = draw(_values)
    return yaml.safe_dump(data, sort_keys=draw(st.booleans()), allow_unicode=draw(st.booleans()),
                          default_flow_style=draw(st.sampled_from([None, True, False])))


@settings(max_examples=200, **SETTINGS)
@given(_tasks())
def test_documents_from_generated_data(text):
    assert_safe(text)


@settings(max_examples=200, **SETTINGS)
@given(st.text(max_size=300) | st.text(alphabet="abp -:?[]{},#&*!|>'\"%@`\\\t\n01.e", max_size=120))
def test_raw_text(text):
    assert_safe(text)


@settings(max_examples=100, **SETTINGS)
@given(st.binary(max_size=300))
def test_raw_bytes(data):
    assert_safe(data)


def test_the_generators_reach_both_outcomes():
    """The mutations keep some documents valid (so the comparison with YAML is exercised)."""
    import random
    rng = random.Random(0)
    outcomes = [fuzz.check(fuzz.generate(rng)[1])["outcome"] for _ in range(300)]
    assert outcomes.count("accepted") > 30 and outcomes.count("refused") > 150
    assert mtdf.parse(fuzz.BASES[4]).keyframes[3].orientation is not None
