"""Sweeps on a Dask cluster give exactly the local results (LocalCluster on loopback)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

distributed = pytest.importorskip(
    "distributed", reason="dask[distributed] is not installed (optional extra 'dask')")

from hyst_vsc_ros.commands import sweep  # noqa: E402
from hyst_vsc_ros.distributed import run_chunks  # noqa: E402

CONFIG = Path(__file__).resolve().parents[1] / "config"

pytestmark = pytest.mark.slow  # a cluster start and a 10 s connection timeout


def _square_chunk(chunk: list[int]) -> list[int]:
    return [c * c for c in chunk]


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  protocol="tcp", host="127.0.0.1",
                                  dashboard_address=None) as c:
        assert c.scheduler_address.startswith("tcp://127.0.0.1:")
        yield c


def _strip(runs: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "run_wall"} for r in runs]


def test_run_chunks_keeps_chunk_order_everywhere(cluster):
    chunks = [[i, i + 1] for i in range(0, 20, 2)]
    want = [_square_chunk(c) for c in chunks]
    seen = []
    got = run_chunks(chunks, _square_chunk, cluster.scheduler_address,
                     progress=lambda d, t: seen.append((d, t)))
    assert got == want
    assert seen[-1] == (10, 10) and [d for d, _ in seen] == list(range(1, 11))
    assert run_chunks(chunks, _square_chunk, workers=2) == want  # local process pool
    assert run_chunks(chunks, _square_chunk) == want              # this process
    with distributed.Client(cluster.scheduler_address) as client:  # a Client works too
        assert run_chunks(chunks, _square_chunk, client) == want


def test_sweep_on_the_cluster_equals_the_local_sweep(cluster, tmp_path):
    common = [str(CONFIG / "fig3.yaml"), "-n", "6", "--seed", "2", "--duration", "0.3",
              "--chunk-size", "2"]
    assert sweep.main([*common, "--workers", "1", "--out", str(tmp_path / "local")]) in (0, 1)
    assert sweep.main([*common, "--scheduler", cluster.scheduler_address,
                       "--out", str(tmp_path / "dask")]) in (0, 1)
    local = json.loads((tmp_path / "local" / "sweep.json").read_text())
    remote = json.loads((tmp_path / "dask" / "sweep.json").read_text())
    assert len(local["runs"]) == 6
    assert json.dumps(_strip(remote["runs"])) == json.dumps(_strip(local["runs"]))
    assert json.dumps(remote["summary"]) == json.dumps(local["summary"])
    assert remote["success_rate"] == local["success_rate"]


def test_design_map_on_the_cluster_equals_the_local_map(cluster, tmp_path):
    from hyst_vsc_ros.commands import design_map as design_map_cmd

    common = [str(CONFIG / "fig3.yaml"), "--lambda", "4:8:2", "--epsilon", "0.05",
              "--duration", "0.3", "--chunk", "1"]
    assert design_map_cmd.main([*common, "--out", str(tmp_path / "local")]) == 0
    assert design_map_cmd.main([*common, "--scheduler", cluster.scheduler_address,
                                "--out", str(tmp_path / "dask")]) == 0
    local = json.loads((tmp_path / "local" / "design_map.json").read_text())
    remote = json.loads((tmp_path / "dask" / "design_map.json").read_text())
    assert local["metrics"] == remote["metrics"] and local["lambda"] == [4.0, 8.0]


def test_unreachable_scheduler_is_one_line_exit_2(tmp_path, capsys):
    code = sweep.main([str(CONFIG / "fig3.yaml"), "-n", "2", "--duration", "0.1",
                       "--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 2
    assert "hyst-vsc sweep: error: cannot reach the Dask scheduler" in err
    assert "Traceback" not in err
    assert not (tmp_path / "x").exists()


def test_design_map_with_an_unreachable_scheduler_is_one_line_exit_2(tmp_path, capsys):
    from hyst_vsc_ros.commands import design_map as design_map_cmd

    code = design_map_cmd.main([str(CONFIG / "fig3.yaml"), "--lambda", "5", "--epsilon",
                                "0.05", "--duration", "0.1", "--scheduler",
                                "tcp://127.0.0.1:9", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert code == 2
    assert "hyst-vsc design-map: error: cannot reach the Dask scheduler" in err
    assert "Traceback" not in err
    assert not (tmp_path / "x").exists()
