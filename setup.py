"""setup.py for two readers: pip (with pyproject.toml) and catkin_python_setup().

Project metadata lives in pyproject.toml. This file passes what catkin needs,
because catkin runs it with setuptools.setup() replaced by a function that records
its keyword arguments: `version` (must equal package.xml's, catkin checks),
`packages` and `package_dir` (src layout); plus `license` (see pyproject.toml).
Options catkin does not support in the devel space (entry_points, ...) stay in
pyproject.toml, which catkin never reads.
"""

import os
import re

from setuptools import find_packages, setup

HERE = os.path.dirname(os.path.abspath(__file__))


def read_version():
    """__version__ from the package, without importing it."""
    path = os.path.join(HERE, "src", "smach_introspection", "__init__.py")
    with open(path, encoding="utf-8") as f:
        match = re.search(r'^__version__ = "([^"]+)"', f.read(), re.M)
    if not match:
        raise RuntimeError("no __version__ in " + path)
    return match.group(1)


setup(
    version=read_version(),  # "version" and "license" are dynamic in pyproject.toml
    license="BSD-3-Clause",  # as in package.xml
    # Includes the generated msg/srv subpackages when they exist (make msgs).
    packages=find_packages(os.path.join(HERE, "src")),
    package_dir={"": "src"},
    package_data={"smach_introspection.viewer": ["static/*"]},  # the live viewer's page
    include_package_data=True,
)
