"""Parameter files and ``-p`` as rclpy itself parses them, against ``io/yaml_config.py``.

Each case runs ``rclpy.init(args=[...])`` in a fresh context with exactly the arguments a
``ros2 run hyst_vsc_ros <node> --ros-args ...`` command passes, builds the node's
parameters (:class:`~hyst_vsc_ros.nodes.parameters.NodeParameters`, what every node does)
on a node in a namespace, and reads them back with ``get_parameter``; the package's own
loader must give the same values for that namespace.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest
from helpers import node_refusal
from ros_helpers import CONFIG, FIG3

from hyst_vsc_ros import experiment
from hyst_vsc_ros.io.yaml_config import load_params_file, node_params

pytestmark = pytest.mark.ros

NODES = ("plant", "actuator", "controller")
NAMESPACES = ("", "robot1", "a/b")


@contextmanager
def ros_node(kind: str, ros_args: list[str], namespace: str = "") -> Iterator[Any]:
    """``kind``'s declared parameters after ``rclpy.init(args=[kind, '--ros-args', ...])``."""
    import rclpy
    from rclpy.node import Node

    from hyst_vsc_ros.nodes.parameters import NodeParameters

    ctx = rclpy.Context()
    rclpy.init(args=[kind, "--ros-args", *ros_args], context=ctx)
    node = Node(kind, namespace=namespace, context=ctx)
    try:
        NodeParameters(node, kind)
        yield node
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def values(node: Any, kind: str) -> dict[str, Any]:
    return {n: node.get_parameter(n).value for n in experiment.NODE_PARAMS[kind]}


@pytest.mark.parametrize("namespace", NAMESPACES)
@pytest.mark.parametrize("path", sorted(CONFIG.glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_configs_apply_in_every_namespace_as_the_loader_says(path, namespace):
    sections = load_params_file(path)
    for kind in NODES:
        expected = {n: v for n, v in node_params(sections, kind, namespace).items()
                    if n in experiment.NODE_PARAMS[kind]}
        assert set(expected) == set(experiment.NODE_PARAMS[kind])  # no default is implied
        with ros_node(kind, ["--params-file", str(path)], namespace) as node:
            assert values(node, kind) == expected, (kind, namespace)


@pytest.mark.parametrize("namespace", NAMESPACES)
def test_a_node_section_under_any_namespace_applies_in_ros_and_offline(tmp_path, namespace):
    f = tmp_path / "ns.yaml"
    f.write_text(FIG3.read_text() +
                 "/**/controller:\n  ros__parameters:\n    lambda: 9.0\n    x_ref: 0.25\n"
                 "/*/controller:\n  ros__parameters:\n    epsilon: 0.07\n")
    expected = node_params(load_params_file(f), "controller", namespace)
    assert expected["lambda"] == 9.0 and expected["x_ref"] == 0.25
    assert expected["epsilon"] == (0.07 if namespace == "robot1" else 0.05)
    with ros_node("controller", ["--params-file", str(f)], namespace) as node:
        got = values(node, "controller")
    assert {k: got[k] for k in ("lambda", "x_ref", "epsilon")} == {
        k: expected[k] for k in ("lambda", "x_ref", "epsilon")}


def test_p_after_the_file_overrides_it_as_the_readme_command_passes_it():
    # ros2 run hyst_vsc_ros controller --ros-args --params-file config/fig3.yaml -p lambda:=5.0
    assert node_params(load_params_file(FIG3), "controller")["lambda"] == 7.0
    for namespace in NAMESPACES:
        with ros_node("controller", ["--params-file", str(FIG3), "-p", "lambda:=5.0"],
                      namespace) as node:
            assert node.get_parameter("lambda").value == 5.0
            assert node.get_parameter("epsilon").value == 0.05  # the rest from the file


def test_numbers_typed_as_text_are_doubles_at_start_up():
    from rclpy.parameter import Parameter

    # YAML 1.1 reads 1e-3 as a string, and an integer for a double is accepted as well
    with ros_node("controller", ["--params-file", str(FIG3), "-p", "epsilon:=1e-3",
                                 "-p", "lambda:=6"]) as node:
        eps = node.get_parameter("epsilon")
        assert eps.type_ == Parameter.Type.DOUBLE and eps.value == 1e-3
        assert node.get_parameter("lambda").value == 6.0


@pytest.mark.parametrize(("arg", "why"), [
    ("lambda:=nan", "lambda"),        # parses as NaN: out of every range
    ("lamda:=3.0", "unknown parameter 'lamda' for node /controller (--params-file or -p); "
                   "did you mean 'lambda'?"),
])
def test_bad_start_up_values_are_config_errors(arg, why):
    with pytest.raises(experiment.ConfigError) as info:
        with ros_node("controller", ["--params-file", str(FIG3), "-p", arg]):
            pass
    assert why in str(info.value)


def test_an_unknown_key_in_a_file_stops_the_node_process_with_exit_2(tmp_path):
    from ros_helpers import NodeProcess, unique_ns

    bad = tmp_path / "typo.yaml"
    bad.write_text(FIG3.read_text() + "/**/controller:\n  ros__parameters:\n    lamda: 3.0\n")
    ns = unique_ns("typo")
    out = node_refusal(NodeProcess("controller", tmp_path, ns=ns, params_file=bad), 60)
    assert (f"unknown parameter 'lamda' for node {ns}/controller (--params-file or -p); "
            f"did you mean 'lambda'?") in out, out



@pytest.mark.parametrize(("rule", "why"), [
    ("lambda:=fast", "-p lambda:=fast: lambda must be a number, got 'fast'"),
    ("lambda:=nan", "-p lambda:=nan: lambda must be finite, got nan"),
    ("law:=magic", "-p law:=magic: law must be one of theorem, lemma, smc, pd; got 'magic'"),
    ("controller:lamda:=3.0", "unknown parameter 'lamda' for -p controller:lamda:=3.0; "
                              "did you mean 'lambda'?"),
])
def test_p_rules_are_checked_before_rcl_can_drop_them(rule, why):
    from hyst_vsc_ros.nodes.parameters import check_param_rules

    # after a file that sets lambda, rcl keeps 7.0 for -p lambda:=fast (a type change)
    with ros_node("controller", ["--params-file", str(FIG3), "-p", "lambda:=fast"]) as node:
        assert node.get_parameter("lambda").value == 7.0
    argv = ["controller", "--ros-args", "--params-file", str(FIG3), "-p", rule]
    with pytest.raises(experiment.ConfigError) as info:
        check_param_rules(argv)
    assert str(info.value) == why
    check_param_rules(["controller", "--ros-args", "-p", "lambda:=5", "-p", "epsilon:=1e-3",
                       "-p", "use_sim_time:=true", "--", "-p", "not:=checked"])


def test_a_bad_p_rule_stops_the_node_process_with_exit_2(tmp_path):
    from ros_helpers import NodeProcess, unique_ns

    out = node_refusal(NodeProcess("controller", tmp_path, ns=unique_ns("badp"),
                                   params={"lambda": "fast"}), 60)
    assert "-p lambda:=fast: lambda must be a number, got 'fast'" in out, out
