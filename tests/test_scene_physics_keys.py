"""Scene files' `mass:` and `friction:` (for the physics check; MoveIt's messages carry no
masses): read into the file's metadata, kept when the scene is saved, refused by name and
line when not a number > 0."""
import pytest

from lfd_scene_sync import scene_file
from lfd_scene_sync.scene_file import SceneError

TEXT = """name: t
frame: base_link
objects:
- id: cube
  pose: {position: [0.5, 0.0, 0.02]}
  mass: 0.25
  friction: 0.4
  shapes:
  - box: [0.04, 0.04, 0.04]
- id: plate
  shapes:
  - box: [0.2, 0.2, 0.01]
"""


def test_mass_and_friction_are_read_and_saved_again():
    from pathlib import Path
    from lfd_scene_sync.scene import PlanningScene, RobotFrames
    from lfd_task_planner.description.model import RobotModel, expand_xacro
    loaded = scene_file.loads(TEXT)
    assert loaded.metadata["physics"] == {"cube": {"mass": 0.25, "friction": 0.4}}
    robot = RobotFrames(RobotModel.from_xml(expand_xacro(
        Path(__file__).resolve().parents[1] / "robots/gp8/urdf/gp8_cell.xacro")))
    scene = PlanningScene(robot, "t")
    scene.apply(loaded.diff)
    text = scene_file.dumps(scene, loaded.metadata)
    assert "mass: 0.25" in text and "friction: 0.4" in text
    assert scene_file.loads(text).metadata["physics"] == {"cube": {"mass": 0.25, "friction": 0.4}}


@pytest.mark.parametrize("bad", ["0", "-1", "heavy", "true", ".nan", ".inf"])
def test_a_mass_that_is_not_a_positive_number_is_refused_by_name_and_line(bad):
    with pytest.raises(SceneError, match=r"<scene>:4: objects\[0\] 'cube': mass must be a number > 0"):
        scene_file.loads(TEXT.replace("mass: 0.25", f"mass: {bad}"))
