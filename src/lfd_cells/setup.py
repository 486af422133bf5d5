"""Makes the ROS-free core of lfd_cells importable from the catkin devel space."""
from setuptools import setup
from catkin_pkg.python_setup import generate_distutils_setup

setup(**generate_distutils_setup(packages=["lfd_cells"], package_dir={"": "src"}))
