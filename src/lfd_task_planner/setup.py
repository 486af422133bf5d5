"""Makes the ROS-free core of lfd_task_planner importable from the catkin devel space."""
from setuptools import setup
from catkin_pkg.python_setup import generate_distutils_setup

setup(**generate_distutils_setup(
    packages=["lfd_task_planner", "lfd_task_planner.kinematics", "lfd_task_planner.collision",
              "lfd_task_planner.task", "lfd_task_planner.task.keyframes", "lfd_task_planner.export",
              "lfd_task_planner.description", "lfd_task_planner.physics"],
    package_dir={"": "src"}))
