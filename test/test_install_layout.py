"""The installed layout: what `ros2 run gaze_nav X` and `ros2 launch` need after `pip install .`."""

import os
import pathlib
import stat
import subprocess
import sys
import zipfile

import pytest

from gaze_nav.executables import NODE_EXECUTABLES, TOOL_EXECUTABLES

ROOT = pathlib.Path(__file__).resolve().parents[1]
DATA = "gaze_nav-0.1.0.data/data/"


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
                    "-w", str(out), str(ROOT)], check=True, cwd=tmp_path_factory.mktemp("cwd"))
    (path,) = out.glob("gaze_nav-*.whl")
    return zipfile.ZipFile(path)


def test_wheel_carries_the_ament_layout(wheel):
    names = set(wheel.namelist())
    for required in ("share/ament_index/resource_index/packages/gaze_nav", "share/gaze_nav/package.xml",
                     "share/gaze_nav/config/gaze_nav.yaml"):
        assert DATA + required in names, required
    for name in NODE_EXECUTABLES:
        info = wheel.getinfo(DATA + "lib/gaze_nav/" + name)
        assert (info.external_attr >> 16) & stat.S_IXUSR, f"lib/gaze_nav/{name} is not executable"
        assert f"../../bin/{name}" in wheel.read(info).decode()


def test_console_scripts_are_declared_from_one_list(wheel):
    (entry_points,) = [n for n in wheel.namelist() if n.endswith("entry_points.txt")]
    text = wheel.read(entry_points).decode()
    for name, target in {**NODE_EXECUTABLES, **TOOL_EXECUTABLES}.items():
        assert f"{name} = {target}" in text


@pytest.mark.skipif(not (pathlib.Path(sys.prefix) / "lib" / "gaze_nav").is_dir(),
                    reason="the package is not pip-installed into this environment")
def test_installed_prefix_layout():
    prefix = pathlib.Path(sys.prefix)
    assert (prefix / "share/ament_index/resource_index/packages/gaze_nav").is_file()
    assert (prefix / "share/gaze_nav/package.xml").is_file()
    assert (prefix / "share/gaze_nav/config/gaze_nav.yaml").is_file()
    for name in NODE_EXECUTABLES:
        shim = prefix / "lib/gaze_nav" / name
        assert shim.is_file() and os.access(shim, os.X_OK), shim
        assert (prefix / "bin" / name).is_file(), name


def test_readme_parameter_table_is_what_the_nodes_declare():
    from gaze_nav.tools.param_table import BEGIN, END, render

    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    table = readme.split(BEGIN, 1)[1].split(END, 1)[0].strip()
    assert table == render(), "README parameter table is stale: python -m gaze_nav.tools.param_table"
