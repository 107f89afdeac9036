"""The package as pip sees it: a wheel builds, passes ``twine check``, carries the share
files (configs, launch file, Foxglove layout) and requires the runtime set of
requirements.txt (the ROS 2 wheels as the extra "ros")."""

from __future__ import annotations

import email
import importlib.util
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


def _requirements() -> list[str]:
    lines = (ROOT / "requirements.txt").read_text().splitlines()
    return [r for r in (line.split("#")[0].strip() for line in lines) if r]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    if importlib.util.find_spec("build") is None:
        pytest.skip("the 'build' package is not installed (test set: requirements-dev.txt)")
    out = tmp_path_factory.mktemp("dist")
    src = tmp_path_factory.mktemp("src") / "hyst_vsc_ros"  # the build writes beside setup.py
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".venv", ".git", "runs", "build", "dist", "install", "log", "*.egg-info",
        "__pycache__", ".pytest_cache", ".hypothesis"))
    res = subprocess.run([sys.executable, "-m", "build", "--wheel", "--no-isolation",
                          "--outdir", str(out), str(src)], capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    (whl,) = out.glob("hyst_vsc_ros-*.whl")
    return whl


def test_wheel_passes_twine_check(wheel):
    if importlib.util.find_spec("twine") is None:
        pytest.skip("twine is not installed (test set: requirements-dev.txt)")
    res = subprocess.run([sys.executable, "-m", "twine", "check", "--strict", str(wheel)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "PASSED" in res.stdout


def test_wheel_carries_share_files_entry_points_and_runtime_requirements(wheel):
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
        meta = email.message_from_bytes(zf.read(next(n for n in names
                                                     if n.endswith("METADATA"))))
        entry = zf.read(next(n for n in names if n.endswith("entry_points.txt"))).decode()
    share = "hyst_vsc_ros-0.1.0.data/data/share/hyst_vsc_ros/"
    for path in ("layouts/hyst_vsc.json", "config/fig3.yaml", "launch/hyst_vsc.launch.py",
                 "package.xml"):
        assert share + path in names
    assert "hyst-vsc = hyst_vsc_ros.cli:main" in entry
    required = meta.get_all("Requires-Dist")
    for req in _requirements():
        if req.startswith("ros-"):
            assert f"{req}; extra == \"ros\"" in required
        else:
            assert req in required
    assert meta["Description-Content-Type"] == "text/markdown"
