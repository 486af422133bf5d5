"""The joint convention (lfd_task_planner.description.joint_convention, issue 20 item 1):
controller axis values from URDF joint values and back, the vendors' J2/J3 linkage rules as
their drivers state them, the YAML form of controller.yaml with errors naming the field, and a
Hypothesis round trip over random conventions and configurations. The shipped cells state theirs."""
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lfd_task_planner.description.joint_convention import (JointConvention, JointConventionError, from_controller_yaml,
                                                           j23_coupling, load)

REPO = Path(__file__).resolve().parents[1]
Q = np.array([0.3, -0.7, 0.45, 1.1, -0.2, 2.5])


def test_identity_changes_nothing():
    c = JointConvention()
    assert c.is_identity and c.couplings == () and "identity" in c.describe()
    out = c.to_controller(Q)
    assert out.dtype == float and np.array_equal(out, Q) and out is not Q
    assert np.array_equal(c.from_controller(Q), Q)


def test_fanuc_linkage_is_j3_minus_j2():
    # fanuc_driver: J3_controller = J3_urdf - J23_factor * J2_urdf (J23_factor 1 for the LR Mate 200iC)
    c = j23_coupling(-1, "fanuc_driver J23_factor 1")
    out = c.to_controller(Q)
    assert out[2] == pytest.approx(Q[2] - Q[1], abs=1e-15)
    assert np.array_equal(np.delete(out, 2), np.delete(Q, 2))
    assert c.describe() == "J3 = J3_urdf - 1*J2_urdf (fanuc_driver J23_factor 1)"
    assert not c.is_identity


def test_abb_coupled_is_j3_plus_j2():
    c = JointConvention.from_dict({"source": "abb_driver J23_coupled true",
                                   "couplings": [{"axis": 3, "from": 2, "factor": 1.0}]})
    out = c.to_controller(Q)
    assert out[2] == pytest.approx(Q[2] + Q[1], abs=1e-15)
    assert c.describe().startswith("J3 = J3_urdf + 1*J2_urdf")


def test_signs_offsets_and_batches():
    c = JointConvention(((2, 1, -1.0),), (1, -1, 1, 1, 1, -1), (0, 0.1, 0, 0, -0.5, 0), "test")
    want = Q.copy()
    want[2] = Q[2] - Q[1]
    want *= [1, -1, 1, 1, 1, -1]
    want += [0, 0.1, 0, 0, -0.5, 0]
    assert np.allclose(c.to_controller(Q), want, atol=1e-15)
    batch = np.stack([Q, -Q, 2 * Q]).reshape(3, 1, 6)          # (..., n): any leading shape
    out = c.to_controller(batch)
    assert out.shape == batch.shape
    assert np.allclose(out[1, 0], c.to_controller(-Q)) and np.allclose(c.from_controller(out), batch, atol=1e-14)
    assert c.describe().startswith("J2 = -J2_urdf + 0.1; J3 = J3_urdf - 1*J2_urdf; J5 = J5_urdf - 0.5; J6 = -J6_urdf")


def test_inverse_is_exact_for_unit_factors():
    c = j23_coupling(1, "abb")
    rng = np.random.default_rng(3)
    q = rng.uniform(-3, 3, (1000, 6))
    back = c.from_controller(c.to_controller(q))
    assert np.abs(back - q).max() <= 4 * np.finfo(float).eps * 6


def test_yaml_round_trip():
    c = JointConvention(((2, 1, -1.0),), (1, 1, 1, -1, 1, 1), (0, 0, 0, 0.25, 0, 0), "robot_interface.launch")
    d = c.to_dict()
    assert d["couplings"] == [{"axis": 3, "from": 2, "factor": -1.0}]          # 1-based, as integrators write
    text = yaml.safe_dump({"controller_protocol": "ros_industrial", "joint_convention": d})
    again = from_controller_yaml(yaml.safe_load(text))
    assert again == c


@pytest.mark.parametrize("data, field", [
    ("not a mapping", "joint_convention: must be a mapping"),
    ({"coupling": []}, "joint_convention.coupling: unknown key"),
    ({"couplings": {"axis": 3}}, "joint_convention.couplings: must be a list"),
    ({"couplings": [{"axis": 3, "from": 2}]}, r"joint_convention.couplings\[0\].factor: missing"),
    ({"couplings": [{"axis": 0, "from": 2, "factor": 1}]}, r"couplings\[0\].axis: must be an axis number from 1"),
    ({"couplings": [{"axis": 3, "from": 2.5, "factor": 1}]}, r"couplings\[0\].from: must be an axis number"),
    ({"couplings": [{"axis": 3, "from": 2, "factor": "one"}]}, r"couplings\[0\].factor: must be a finite"),
    ({"couplings": [{"axis": 3, "from": 2, "factor": float("nan")}]}, r"couplings\[0\].factor"),
    ({"couplings": [{"axis": 3, "from": 2, "factor": 1, "to": 4}]}, r"couplings\[0\].to: unknown key"),
    ({"couplings": [{"axis": 3, "from": 3, "factor": 1}]}, r"couplings\[0\]: axis 3 cannot be coupled to itself"),
    ({"couplings": [{"axis": 3, "from": 2, "factor": 1}, {"axis": 2, "from": 1, "factor": 1}]},
     r"couplings\[0\].from: axis 2 is itself the target of a coupling"),
    ({"couplings": [{"axis": 3, "from": 2, "factor": 1}, {"axis": 3, "from": 2, "factor": 1}]},
     r"couplings\[1\]: axis 3 is coupled to axis 2 twice"),
    ({"signs": [1, 1, 0, 1, 1, 1]}, r"joint_convention.signs\[2\]: must be 1 or -1"),
    ({"signs": "1 1 1"}, "joint_convention.signs: must be a list"),
    ({"offsets": [0, 0, "x", 0, 0, 0]}, r"joint_convention.offsets\[2\]: must be a finite number"),
    ({"signs": [1] * 6, "offsets": [0] * 5}, "6 signs but 5 offsets"),
    ({"source": ""}, "joint_convention.source: must be a text"),
])
def test_bad_yaml_names_the_field(data, field):
    with pytest.raises(JointConventionError, match=field):
        JointConvention.from_dict(data)


def test_wrong_axis_count_names_the_field():
    c = JointConvention.from_dict({"couplings": [{"axis": 7, "from": 2, "factor": 1}]})
    with pytest.raises(JointConventionError, match=r"couplings\[0\]: axis 7 \(1-based\) does not exist"):
        c.to_controller(Q)
    with pytest.raises(JointConventionError, match="signs: 5 values for 6 axes"):
        JointConvention(signs=(1,) * 5).to_controller(Q)
    with pytest.raises(JointConventionError, match="scalar"):
        JointConvention().to_controller(1.0)
    with pytest.raises(JointConventionError, match=r"couplings\[0\]: the source axis 1 is itself the target"):
        JointConvention(((2, 1, 1.0), (1, 0, 1.0)))


def test_controller_yaml_without_the_key_is_identity(tmp_path):
    assert from_controller_yaml({"controller_protocol": "motoros"}).is_identity
    path = tmp_path / "controller.yaml"
    path.write_text("controller_protocol: abb_rapid\njoint_convention:\n  couplings: [{axis: 3, from: 2, factor: x}]\n")
    with pytest.raises(JointConventionError, match=rf"{path}: joint_convention.couplings\[0\].factor"):
        load(path)


@pytest.mark.parametrize("cell", ["gp8", "irb1600"])
def test_shipped_cells_state_identity_with_the_reason(cell):
    path = REPO / f"robots/{cell}/config/controller.yaml"
    raw = yaml.safe_load(path.read_text())
    assert "joint_convention" in raw, f"{path} does not state its joint convention"
    c = load(path)
    assert c.is_identity and len(c.source) > 40          # says why, not just "identity"


# ------------------------------------------------------------------------- fuzz
@st.composite
def conventions(draw):
    n = draw(st.integers(3, 9))
    axes = list(range(n))
    sources = draw(st.lists(st.sampled_from(axes), unique=True, max_size=n // 2))
    free = [a for a in axes if a not in sources]
    couplings = []
    for target in draw(st.lists(st.sampled_from(free), unique=True, max_size=len(free))) if sources else []:
        for src in draw(st.lists(st.sampled_from(sources), unique=True, min_size=1)):
            couplings.append((target, src, draw(st.floats(-3, 3, allow_nan=False))))
    signs = tuple(draw(st.lists(st.sampled_from([1, -1]), min_size=n, max_size=n))) if draw(st.booleans()) else ()
    offsets = tuple(draw(st.lists(st.floats(-4, 4), min_size=n, max_size=n))) if draw(st.booleans()) else ()
    return n, JointConvention(tuple(couplings), signs, offsets, "fuzz")


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(conventions(), st.data())
def test_round_trip_fuzz(nc, data):
    n, c = nc
    q = np.array(data.draw(st.lists(st.floats(-2 * math.pi, 2 * math.pi), min_size=n, max_size=n)))
    ctrl = c.to_controller(q)
    assert np.allclose(c.from_controller(ctrl), q, rtol=0, atol=1e-12)
    assert np.allclose(c.to_controller(c.from_controller(q)), q, rtol=0, atol=1e-12)
    # the formula of the contract, evaluated independently
    want = [(c.signs[a] if c.signs else 1) * (q[a] + sum(k * q[f] for b, f, k in c.couplings if b == a))
            + (c.offsets[a] if c.offsets else 0.0) for a in range(n)]
    assert np.allclose(ctrl, want, rtol=0, atol=1e-12)
    assert JointConvention.from_dict(yaml.safe_load(yaml.safe_dump(c.to_dict()))) == c
