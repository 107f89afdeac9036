"""The package as a ROS 2 user gets it: ``colcon build``, ``ros2 run``-style start, launch file.

The package source is copied into ``<tmp>/src`` and built with ``colcon build
--base-paths src``.  Each executable is found the way ``ros2 run`` finds it
(``ament_index_python.get_package_prefix`` with ``AMENT_PREFIX_PATH`` = the install
prefix, then ``lib/hyst_vsc_ros/<exe>``) and started with ``--ros-args -r __node:=...``
and only the INSTALLED package on ``PYTHONPATH``.  ``ros2 launch`` is not available
here: the launch file is tested in ``test_launch.py``.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from pathlib import Path

import pytest
from ros_helpers import PY, ROOT, NodeProcess, Probe, ros_env, unique_ns

pytestmark = pytest.mark.ros

PKG = "hyst_vsc_ros"
EXECUTABLES = ("plant", "actuator", "controller", "sim_container", "recorder", "player",
               "exciter", "hyst-vsc")


@pytest.fixture(scope="module")
def install(tmp_path_factory) -> Path:
    """Build the package with colcon; the workspace's install/ directory."""
    colcon = shutil.which("colcon") or str(Path(PY).with_name("colcon"))
    if not Path(colcon).exists():
        pytest.skip("colcon is not installed")
    ws = tmp_path_factory.mktemp("ws")
    shutil.copytree(ROOT, ws / "src" / PKG, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "install", "log", "__pycache__", "*.egg-info", ".*cache",
        ".hypothesis", "runs"))
    env = dict(os.environ, PATH=f"{Path(PY).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    res = subprocess.run([colcon, "build", "--base-paths", "src"], cwd=ws, env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    return ws / "install"


def _prefix_env(install: Path) -> dict[str, str]:
    """What sourcing install/setup.bash gives (ament prefix, the installed modules only)."""
    prefix = install / PKG
    site = next(prefix.glob("lib/python3*/site-packages"))
    return {"AMENT_PREFIX_PATH": str(prefix), "PYTHONPATH": str(site)}


def test_colcon_installs_executables_config_and_launch(install):
    share = install / PKG / "share" / PKG
    for name in ("fig3.yaml", "fig4_switching.yaml", "backlash.yaml", "deadzone.yaml"):
        assert (share / "config" / name).is_file(), name
    assert (share / "launch" / "hyst_vsc.launch.py").is_file()
    assert (share / "package.xml").is_file()
    assert (install / PKG / "share" / "ament_index" / "resource_index" / "packages" / PKG).exists()
    for exe in EXECUTABLES:
        path = install / PKG / "lib" / PKG / exe
        assert path.is_file() and os.access(path, os.X_OK), exe


def _find_executable(install: Path, exe: str) -> Path:
    """As ``ros2 run``: the package prefix from the ament index, then lib/<pkg>/<exe>."""
    code = ("import sys; from ament_index_python.packages import get_package_prefix; "
            f"print(get_package_prefix({PKG!r}))")
    env = dict(os.environ, **_prefix_env(install))
    out = subprocess.run([PY, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout.strip()
    assert Path(out) == install / PKG
    return Path(out) / "lib" / PKG / exe


def test_installed_nodes_come_up_answer_parameters_and_exit_on_sigint(install, tmp_path):
    from rclpy.parameter import parameter_value_to_python

    ns = unique_ns("col")
    installed = (install / PKG / "share" / PKG / "config" / "fig3.yaml").read_text()
    config = tmp_path / "fig3_seed7.yaml"  # the installed file with two /** values changed
    config.write_text(installed.replace("seed: 1", "seed: 7").replace("d: 0.0", "d: 0.5"))
    assert config.read_text().count(": 7") and "d: 0.5" in config.read_text()
    probe = Probe(ns)
    procs: dict[str, NodeProcess] = {}
    try:
        for node in ("plant", "actuator", "controller"):
            exe = _find_executable(install, node)
            argv = [str(exe), "--ros-args", "-r", f"__ns:={ns}", "-r", f"__node:=my_{node}",
                    "--params-file", str(config)]
            procs[node] = NodeProcess(node, tmp_path, ns=ns, argv=argv,
                                      env=_prefix_env(install))
        for node, p in procs.items():
            client = probe.param_client(f"my_{node}", p.output)  # its parameter services answer
            name, expected = {"controller": ("rho.d", 0.5)}.get(node, ("seed", 7))
            values = probe.call(client.get_parameters([name])).values
            assert len(values) == 1, (node, p.output())
            assert parameter_value_to_python(values[0]) == expected, p.output()  # from /**
            assert f".my_{node}]" in p.output()  # logger: <ns>.<remapped node name>
        for p in procs.values():
            rc = p.stop(signal.SIGINT)
            assert rc == 0, p.output()
            assert "Traceback" not in p.output()
    finally:
        for p in procs.values():
            p.stop(signal.SIGKILL)
        probe.close()


def test_installed_nodes_import_the_installed_package(install, tmp_path):
    code = "import hyst_vsc_ros.nodes.controller_node as m; print(m.__file__)"
    env = ros_env(_prefix_env(install))
    env["PYTHONPATH"] = _prefix_env(install)["PYTHONPATH"]
    out = subprocess.run([PY, "-c", code], env=env, cwd=tmp_path, capture_output=True,
                         text=True, check=True).stdout
    assert out.startswith(str(install)), out
    res = subprocess.run([str(_find_executable(install, "hyst-vsc")), "--help"], env=env,
                         cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and "bringup" in res.stdout, res.stdout + res.stderr

