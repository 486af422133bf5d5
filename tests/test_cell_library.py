"""The cell manager's library (lfd_cells.library, ROS-free, no master): a cell added from a
support package's xacro (package://lfd_robots/gp8/urdf/gp8_macro.xacro) and from URDF text
with its meshes uploaded (each written under the library, the URDF renamed to them), listed,
removed; and each refusal is one line, with nothing left in the library: a bad name, a name
taken, a mesh name that leaves the library, too many meshes, too many bytes, a mesh the URDF
does not name, one it names that is neither uploaded nor on ROS_PACKAGE_PATH, a malformed URDF
(generate_cell's reason), a 7-axis chain, generate_cell's own refusals (a missing tip)."""
import re
from pathlib import Path

import pytest

from lfd_cells.library import CellLibrary, CellLibraryError, CellRequest, Limits, mesh_key
from lfd_task_planner.description.cell import locate
from lfd_task_planner.description.cell_generator import CellGenerationError
from lfd_task_planner.description.model import RobotModel, expand_xacro
from test_arm_reach import iiwa_like_urdf

REPO = Path(__file__).resolve().parents[1]
GP8 = "package://lfd_robots/gp8/urdf/gp8_macro.xacro"
SAMPLES = 2000


@pytest.fixture
def library(tmp_path):
    return CellLibrary(tmp_path / "lib", samples=SAMPLES)


MESHES = ("package://gp8_support_here/meshes/visual/base.stl", "package://gp8_support_here/meshes/collision/base.stl")


def box_stl(size):
    import trimesh
    return trimesh.creation.box([size] * 3).export(file_type="stl")


def gp8_upload(tmp_path_factory=None):
    """The GP8 arm as a recorder has it: the URDF text (the project's macro expanded), its base
    drawn and checked with meshes of a support package this machine does not have."""
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        wrapper = Path(tmp) / "gp8.xacro"
        wrapper.write_text('<robot name="motoman_gp8" xmlns:xacro="http://ros.org/wiki/xacro">'
                           '<xacro:include filename="$(find lfd_robots)/gp8/urdf/gp8_macro.xacro"/>'
                           '<xacro:lfd_motoman_gp8 prefix=""/></robot>')
        urdf = expand_xacro(wrapper)
    visual, collision = MESHES
    urdf, n = re.subn(r'(<link name="base_link">)',
                      rf'\1<visual><geometry><mesh filename="{visual}"/></geometry></visual>'
                      rf'<collision><origin xyz="0 0 0.03"/><geometry><mesh filename="{collision}"/></geometry>'
                      r'</collision>', urdf, count=1)
    assert n == 1
    return urdf, {visual: box_stl(0.06), collision: box_stl(0.05)}


def left(library):
    """What is in the library folder besides its staging area (which is emptied)."""
    staged = [p for p in (library.folder / ".staging").iterdir() if p.name != "CATKIN_IGNORE"]
    return sorted(p.name for p in library.folder.iterdir() if p.name != ".staging") + staged


def refused(library, request, *needles, kind=CellLibraryError):
    with pytest.raises(kind) as info:
        library.add(request)
    text = str(info.value)
    assert "\n" not in text and all(n in text for n in needles), text
    assert left(library) == [], left(library)
    return text


def test_a_cell_from_a_support_xacro_is_listed_and_removed(library):
    cell, report = library.add(CellRequest("lg8", robot=GP8, controller_address=""))
    assert cell.root == library.folder / "lg8" and cell.controller == "simulated" and cell.protocol == "motoros"
    files = locate(cell.root)
    assert files.name == "lg8" and not files.missing()
    assert "$(find lfd_robots)/gp8/urdf/gp8_macro.xacro" in files.xacro.read_text()
    assert [c.name for c in library.cells()] == ["lg8"] and cell.settings["source"] == GP8
    assert report.kinematics["manipulator"]["solver"] == "analytic"
    with pytest.raises(CellLibraryError, match="already in the library"):
        library.add(CellRequest("lg8", robot=GP8))
    library.remove("lg8")
    assert library.cells() == [] and left(library) == []
    with pytest.raises(CellLibraryError, match="no cell 'lg8' in the library"):
        library.remove("lg8")


def test_a_cell_from_urdf_text_keeps_its_uploaded_meshes(library, monkeypatch):
    urdf, meshes = gp8_upload()
    cell, _ = library.add(CellRequest("ug8", urdf=urdf, meshes=meshes, home=[0.0] * 6,
                                      controller_protocol="ros_industrial", controller_address="192.168.1.10"))
    arm = (cell.root / "urdf/ug8_arm.urdf").read_text()
    for name, data in meshes.items():
        key = name[len("package://"):]
        assert (cell.root / "meshes" / key).read_bytes() == data
        assert f'filename="package://ug8_cell/meshes/{key}"' in arm and f'filename="{name}"' not in arm
    assert cell.protocol == "ros_industrial" and cell.controller == "ros_industrial at 192.168.1.10"
    # the cell is the package ug8_cell on the library's package path: its meshes resolve there
    monkeypatch.setenv("ROS_PACKAGE_PATH", library.package_path())
    model = RobotModel.from_xml(locate(cell.root).robot_description())
    assert len(model.chain("base_link", "tool0").joint_names) == 6
    mesh = next(s for s in model.links["base_link"].collisions if s.kind == "mesh")
    assert mesh.filename == "package://ug8_cell/meshes/gp8_support_here/meshes/collision/base.stl"
    assert len(mesh.load_mesh().faces) == 12


@pytest.mark.parametrize("name", ["../evil.stl", "/etc/passwd.stl", "package://a/../../b.stl", "a//b.stl",
                                  "a/.hidden/b.stl", "file:///tmp/x.stl", "a/b.txt", "a b/c.stl", ""])
def test_mesh_names_stay_inside_the_library(name):
    with pytest.raises(CellLibraryError) as info:
        mesh_key(name)
    assert "\n" not in str(info.value)


def test_mesh_keys_are_the_urdfs_names():
    assert mesh_key("package://kuka_kr6_support/meshes/kr6_agilus/visual/link_1.dae") == \
        "kuka_kr6_support/meshes/kr6_agilus/visual/link_1.dae"
    assert mesh_key("meshes/base_link.STL") == "meshes/base_link.STL"


def test_uploads_over_the_limits_are_refused_before_anything_is_written(tmp_path):
    urdf, meshes = gp8_upload()
    lib = CellLibrary(tmp_path / "one", Limits(max_meshes=1), samples=SAMPLES)
    refused(lib, CellRequest("c", urdf=urdf, meshes=meshes), "2 meshes uploaded", "limit of 1 (~max_meshes)")
    lib = CellLibrary(tmp_path / "lib", Limits(max_mesh_bytes=10 ** 6, max_total_bytes=2 * 10 ** 6,
                                                max_urdf_bytes=10 ** 5), samples=SAMPLES)
    big = {MESHES[0]: b"\0" * (10 ** 6 + 1)}
    refused(lib, CellRequest("c", urdf=urdf, meshes=big), "over the limit of 1000000 bytes per mesh")
    many = {MESHES[0]: b"\0" * 900000, MESHES[1]: b"\0" * 900000, "package://x/m.stl": b"\0" * 900000}
    refused(lib, CellRequest("c", urdf=urdf, meshes=many), "over the limit of 2000000 bytes")
    refused(lib, CellRequest("c", urdf=urdf + " " * 10 ** 5), "over the limit of 100000 bytes")
    twice = [(MESHES[0], b"1"), (MESHES[0][len("package://"):], b"2")]
    refused(lib, CellRequest("c", urdf=urdf, meshes=twice), "uploaded twice")


def test_refusals_are_one_line_and_leave_nothing(library):
    urdf, meshes = gp8_upload()
    refused(library, CellRequest("my cell", robot=GP8), "a cell name is a letter")
    refused(library, CellRequest("c"), "no robot given")
    refused(library, CellRequest("c", robot=GP8, urdf=urdf), "not both")
    refused(library, CellRequest("c", robot="/etc/passwd"), "package://PKG/PATH")
    refused(library, CellRequest("c", robot="package://no_such_pkg/urdf/x.xacro"), "no_such_pkg")
    refused(library, CellRequest("c", robot=GP8, controller_protocol="profibus"), "is not one of")
    refused(library, CellRequest("c", robot=GP8, controller_address="a;rm -rf /"), "not a host name")
    extra = dict(meshes, **{"package://gp8_support_here/unused.stl": b"solid x"})
    refused(library, CellRequest("c", urdf=urdf, meshes=extra), "the URDF does not name", "unused.stl")
    refused(library, CellRequest("c", urdf=urdf, meshes={MESHES[0]: meshes[MESHES[0]]}),
            "is not uploaded and not found", "collision/base.stl")
    # a malformed URDF: the reason generate_cell gives for it
    text = refused(library, CellRequest("c", urdf=urdf[: len(urdf) // 2]), "URDF")
    assert "Traceback" not in text
    refused(library, CellRequest("c", urdf="<robot name='x'><link name='base_link'/>"), "URDF")
    # a 7-axis chain
    refused(library, CellRequest("seven", urdf=iiwa_like_urdf()), "6-axis arms", "has 7 moving joints")
    # generate_cell's own refusal, word for word
    text = refused(library, CellRequest("c", robot=GP8, tip_link="tool9"), "has no link 'tool9'",
                   kind=CellGenerationError)
    assert text.startswith("the arm ")
