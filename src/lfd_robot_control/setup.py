"""Makes the ROS-free core of lfd_robot_control importable from the catkin devel space."""
from setuptools import setup
from catkin_pkg.python_setup import generate_distutils_setup

setup(**generate_distutils_setup(packages=["lfd_robot_control", "lfd_robot_control.ros_industrial", "lfd_robot_control.abb_rapid",
                                                  "lfd_robot_control.motoros", "lfd_robot_control.kuka_rsi",
                                                  "lfd_robot_control.simulated"], package_dir={"": "src"}))
