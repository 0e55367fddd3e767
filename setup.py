"""ament_python setup for gaze_nav.

Installs the same way with ``pip install .`` (PyPI Jazzy wheels) and with colcon on a ROS install.
Console scripts land in ``<prefix>/bin``; for every node executable a small shim lands in
``<prefix>/lib/gaze_nav`` (where ``ros2 run`` and ``ros2 launch`` look) and execs the console script.
"""

import os
import runpy
import stat
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "gaze_nav"
HERE = os.path.dirname(os.path.abspath(__file__))
_EXECUTABLES = runpy.run_path(os.path.join(HERE, PACKAGE, "executables.py"))
NODES = _EXECUTABLES["NODE_EXECUTABLES"]
TOOLS = _EXECUTABLES["TOOL_EXECUTABLES"]

SHIM = """#!/bin/sh
# ros2 run / ros2 launch look here; the console script lives in <prefix>/bin.
exec "$(dirname "$(readlink -f "$0")")/../../bin/{name}" "$@"
"""


def _write_shims():
    shim_dir = os.path.join("build", "lib_shims")
    os.makedirs(os.path.join(HERE, shim_dir), exist_ok=True)
    paths = []
    for name in NODES:
        rel = os.path.join(shim_dir, name)
        path = os.path.join(HERE, rel)
        with open(path, "w", encoding="utf-8") as shim:
            shim.write(SHIM.format(name=name))
        os.chmod(path, os.stat(path).st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
        paths.append(rel)
    return paths


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["tools/octomap_baseline.cpp"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", sorted(glob("config/*.yaml") + glob("config/*.rviz"))),
        ("share/" + PACKAGE + "/config/scenarios", sorted(glob("config/scenarios/*.yaml"))),
        ("share/" + PACKAGE + "/launch", sorted(glob("launch/*.launch.py"))),
        ("lib/" + PACKAGE, _write_shims()),
    ],
    install_requires=["setuptools", "numpy", "scipy", "opencv-python-headless", "PyYAML", "numba"],
    extras_require={
        "tools": ["rosbags", "matplotlib", "tqdm", "cmeel-octomap", "mcap", "zstandard"],
        "test": ["pytest", "pytest-timeout", "ruff", "hypothesis", "wheel"],
    },
    zip_safe=False,
    maintainer="gaze_nav maintainers",
    maintainer_email="gaze-nav@example.org",
    description="Active gaze for reducing map uncertainty along a path, for the KOBIAN humanoid.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [f"{name} = {target}" for name, target in {**NODES, **TOOLS}.items()],
    },
)
