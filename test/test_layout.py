"""The Foxglove layout shipped in layouts/: every topic it names is in a real run log, and
every diagnostics field it plots is the field its label says (``DIAG_FIELDS``)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from hyst_vsc_ros.cli import main as cli
from hyst_vsc_ros.core.control_step import DIAG_FIELDS
from hyst_vsc_ros.io.bag import open_bag

LAYOUT = Path(__file__).resolve().parents[1] / "layouts" / "hyst_vsc.json"


def _paths(node) -> list[str]:
    """Every message path ("value" or "topicPath") anywhere in the layout."""
    out = []
    if isinstance(node, dict):
        for key, value in node.items():
            if key in ("value", "topicPath") and isinstance(value, str):
                out.append(value)
            else:
                out.extend(_paths(value))
    elif isinstance(node, list):
        for item in node:
            out.extend(_paths(item))
    return out


def _topic(path: str) -> str:
    return re.match(r"(/[^.\[]+)", path).group(1)


@pytest.fixture(scope="module")
def offline_log(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("layout") / "run"
    assert cli(["simulate", "config/fig3.yaml", "--duration", "0.2", "--out", str(out),
                "--no-report"]) == 0
    return out / "log"


def _scripts(doc: dict) -> tuple[set[str], set[str]]:
    """(inputs, outputs) of the layout's user scripts, read from their source."""
    ins, outs = set(), set()
    for node in doc.get("userNodes", {}).values():
        src = node["sourceCode"]
        ins |= set(re.findall(r'"(/[^"]+)"', re.search(r"inputs = \[(.*?)\]", src).group(1)))
        outs.add(re.search(r'output = "([^"]+)"', src).group(1))
    return ins, outs


def test_every_topic_of_the_layout_is_recorded(offline_log):
    doc = json.loads(LAYOUT.read_text())
    assert set(doc) >= {"configById", "layout"}
    ins, outs = _scripts(doc)
    assert outs == {"/studio_script/x_ref"} and all(o.startswith("/studio_script/")
                                                    for o in outs)
    plotted = {_topic(p) for p in _paths(doc["configById"])}
    assert "/studio_script/x_ref" in plotted  # x1 with x_ref
    topics = (plotted - outs) | ins
    assert {"/controller/diagnostics", "/actuator/state", "/v", "/u"} <= topics
    recorded = set(open_bag(offline_log).topics())
    assert topics <= recorded, f"not in a recording: {sorted(topics - recorded)}"


def test_the_layout_panels_are_all_placed_and_plot_the_named_fields():
    doc = json.loads(LAYOUT.read_text())
    placed = re.findall(r'"([A-Za-z]+![A-Za-z0-9]+)"', json.dumps(doc["layout"]))
    assert sorted(placed) == sorted(doc["configById"])
    diag = {}
    for cfg in doc["configById"].values():
        for p in cfg.get("paths", []):
            m = re.fullmatch(r"/controller/diagnostics\.data\[(\d+)\]", p["value"])
            if m:
                diag[p["label"].split(" ")[0]] = int(m.group(1))
    (script,) = doc["userNodes"].values()  # the script reads x1 where DIAG_FIELDS has it
    assert f"data[{DIAG_FIELDS.index('x1')}]; // DIAG_FIELDS" in script["sourceCode"]
    assert diag == {name: DIAG_FIELDS.index(name) for name in ("x1", "s", "x2", "status",
                                                                "segment")} | {
        "Θ": DIAG_FIELDS.index("theta")}
    plane = doc["configById"]["Plot!plane"]
    assert plane["xAxisVal"] == "custom"
    assert plane["xAxisPath"]["value"] == "/actuator/state.data[0]"  # input v
    assert plane["paths"][0]["value"] == "/actuator/state.data[1]"  # output u


@pytest.mark.ros
@pytest.mark.slow
def test_every_topic_of_the_layout_is_in_a_ros_recording(tmp_path):
    """The same on a short real ``hyst-vsc bringup --record`` (a ROS run)."""
    import subprocess

    from ros_helpers import DOMAIN_ID, FIG3, PY, ROOT, ros_env

    out = tmp_path / "log"
    res = subprocess.run([PY, "-m", "hyst_vsc_ros.cli", "bringup", str(FIG3), "--duration",
                          "0.2", "--record", str(out), "--domain-id", str(DOMAIN_ID),
                          "--log-dir", str(tmp_path / "logs")],
                         env=ros_env(), cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    doc = json.loads(LAYOUT.read_text())
    ins, outs = _scripts(doc)
    topics = ({_topic(p) for p in _paths(doc["configById"])} - outs) | ins
    recorded = set(open_bag(out).topics())
    assert topics <= recorded, f"not in a ROS recording: {sorted(topics - recorded)}"
