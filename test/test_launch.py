"""The launch file, without ``launch`` / ``launch_ros`` installed.

``ros2 launch`` is not available here: the file is parsed, and executed against
stand-ins of ``launch`` / ``launch_ros`` that record the actions it creates; the
stand-ins' conditions are then evaluated for each value of the launch arguments, as
``ros2 launch`` would (``IfCondition`` / ``UnlessCondition`` of ``AndSubstitution`` /
``NotSubstitution`` of ``LaunchConfiguration``), to see which processes start with which
arguments and parameters.
"""

from __future__ import annotations

import ast
import itertools
import sys
import types
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "launch" / "hyst_vsc.launch.py"
PKG = "hyst_vsc_ros"
LOOP = ("plant", "actuator", "controller")


def test_launch_file_parses_and_names_the_executables():
    tree = ast.parse(LAUNCH.read_text(), filename=str(LAUNCH))
    funcs = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    assert "generate_launch_description" in funcs
    strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
               and isinstance(n.value, str)}
    assert {"recorder", "sim_container", "fig3.yaml", "params_file", "record",
            "single_process", "wait_for_recorder", "hyst_vsc_ros"} <= strings
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, "id", "") == "Node"]
    assert calls and all(any(k.arg == "executable" for k in c.keywords) for c in calls)


class _Recorded:
    """Stand-in for a launch action / substitution / condition: remembers its arguments."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


def _value(sub: Any, config: dict[str, str]) -> Any:
    """What a stand-in substitution gives with the launch arguments ``config``."""
    kind = type(sub).__name__
    if isinstance(sub, str):
        return sub
    if kind == "LaunchConfiguration":
        return config[sub.args[0]]
    if kind == "AndSubstitution":
        return _true(_value(sub.args[0], config)) and _true(_value(sub.args[1], config))
    if kind == "NotSubstitution":
        return not _true(_value(sub.args[0], config))
    raise AssertionError(f"a substitution the test does not know: {kind}")


def _true(value: Any) -> bool:
    if isinstance(value, bool):
        return value
    assert value in ("true", "false"), value  # launch's own rule for a condition's text
    return value == "true"


def _starts(action: Any, config: dict[str, str]) -> bool:
    cond = action.kwargs.get("condition")
    if cond is None:
        return True
    hit = _true(_value(cond.args[0], config))
    return hit if type(cond).__name__ == "IfCondition" else not hit


@pytest.fixture
def launch(monkeypatch) -> tuple[list[Any], dict[str, dict]]:
    """The launch file's actions and its declared arguments (name -> kwargs)."""
    fake = {name: types.ModuleType(name) for name in (
        "launch", "launch.actions", "launch.conditions", "launch.substitutions",
        "launch_ros", "launch_ros.actions", "launch_ros.parameter_descriptions",
        "ament_index_python", "ament_index_python.packages")}
    fake["launch"].LaunchDescription = _Recorded
    for mod, names in (("launch.actions", ("DeclareLaunchArgument", "SetEnvironmentVariable")),
                       ("launch.conditions", ("IfCondition", "UnlessCondition")),
                       ("launch.substitutions", ("LaunchConfiguration", "AndSubstitution",
                                                 "NotSubstitution")),
                       ("launch_ros.actions", ("Node",)),
                       ("launch_ros.parameter_descriptions", ("ParameterValue",))):
        for name in names:
            setattr(fake[mod], name, type(name, (_Recorded,), {}))
    fake["ament_index_python.packages"].get_package_share_directory = (
        lambda pkg: f"/opt/ws/install/{pkg}/share/{pkg}")
    for name, mod in fake.items():
        monkeypatch.setitem(sys.modules, name, mod)
    ns: dict = {}
    exec(compile(LAUNCH.read_text(), str(LAUNCH), "exec"), ns)
    actions = ns["generate_launch_description"]().args[0]
    args = {a.args[0]: a.kwargs for a in actions if type(a).__name__ == "DeclareLaunchArgument"}
    return actions, args


def _started(actions: list[Any], config: dict[str, str]) -> list[Any]:
    return [a for a in actions if type(a).__name__ == "Node" and _starts(a, config)]


def test_the_default_starts_the_three_nodes_with_the_installed_params_file(launch):
    actions, args = launch
    assert args["params_file"]["default_value"] == (
        "/opt/ws/install/hyst_vsc_ros/share/hyst_vsc_ros/config/fig3.yaml")
    defaults = {name: kw["default_value"] for name, kw in args.items()}
    assert defaults["single_process"] == "false" and defaults["record"] == "false"
    nodes = _started(actions, defaults)
    assert [n.kwargs["executable"] for n in nodes] == list(LOOP)
    for node in nodes:
        assert node.kwargs["package"] == PKG and node.kwargs["name"] == node.kwargs[
            "executable"]
        params, gate = node.kwargs["parameters"]
        assert params.args == ("params_file",)
        # record:=true gates the start on the recorder, as bringup --record does
        value = gate["wait_for_recorder"]
        assert value.args[0].args == ("record",) and value.kwargs == {"value_type": bool}


@pytest.mark.parametrize("single, record", list(itertools.product(("false", "true"), repeat=2)))
def test_each_set_up_starts_its_processes_with_the_same_parameters(launch, single, record):
    actions, args = launch
    config = {name: kw["default_value"] for name, kw in args.items()}
    config.update(single_process=single, record=record)
    started = _started(actions, config)
    exes = [n.kwargs["executable"] for n in started]
    if single == "true":
        assert exes == ["sim_container"]  # one process, the recorder inside it
        (box,) = started
        assert "name" not in box.kwargs  # a name would rename every node in it
        argv = box.kwargs["arguments"]
        if record == "true":
            assert argv[0] == "--record" and argv[1].args == ("bag",)
        else:
            assert argv == []
    else:
        assert exes == (["recorder"] if record == "true" else []) + list(LOOP)
        if record == "true":  # started first, writing to bag
            assert started[0].kwargs["arguments"][0].args == ("bag",)
    for node in started:
        assert node.kwargs["namespace"].args == ("namespace",)
        if node.kwargs["executable"] != "recorder":
            params, gate = node.kwargs["parameters"]
            assert params.args == ("params_file",)
            assert gate["wait_for_recorder"].args[0].args == ("record",)
