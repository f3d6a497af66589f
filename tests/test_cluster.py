"""The through-graph Monte Carlo on Dask distributed (tools.cluster): the same rows as the
in-process runs, graphs that stay up per worker, and a killed worker's runs redone elsewhere
with no row lost and none twice (issue 13, part 2)."""

import os
import signal
import threading

import pytest
from graph_run import clean_stale_shm
from helpers import assert_no_graph_left, heli_sil, rows, wait_for

from heli_sil.evaluation.montecarlo import run_montecarlo, settings_for
from heli_sil.tools.cluster import DaskEngine
from heli_sil.tools.inprocess import InProcessPool


def same(a, b):
    assert [r[:3] for r in a] == [r[:3] for r in b]
    for x, y in zip(a, b, strict=True):
        assert x[3] == pytest.approx(y[3], abs=1e-9) and x[4] == pytest.approx(y[4], abs=1e-9)


def test_a_local_dask_cluster_gives_the_in_process_rows(tmp_path):
    common = ["--runs", "2", "--duration", "2", "--seed", "4", "--no-progress", "--jobs", "2"]
    local = heli_sil("montecarlo", *common, "--out",
                     str(tmp_path / "l"), timeout=300)
    assert local.returncode == 0, local.stderr
    dask = heli_sil("montecarlo", *common, "--through-graph",
                    "--out", str(tmp_path / "d"), timeout=600)
    assert dask.returncode == 0, dask.stdout + dask.stderr
    same(rows(tmp_path / "d"), rows(tmp_path / "l"))
    bags = sorted(p.name for p in (tmp_path / "d" / "bags").iterdir())
    assert bags == ["nnpd_0000", "nnpd_0001", "pid_0000", "pid_0001"]  # shipped back whole
    assert all((tmp_path / "d" / "bags" / b / "metadata.yaml").exists() for b in bags)
    # the in-process Monte Carlo's chunks on a cluster too
    chunks = heli_sil("montecarlo", *common, "--engine", "dask",
                      "--out", str(tmp_path / "c"), timeout=300)
    assert chunks.returncode == 0, chunks.stderr
    same(rows(tmp_path / "c"), rows(tmp_path / "l"))


def test_a_killed_worker_s_runs_are_redone_elsewhere_no_row_lost_none_twice(tmp_path,
                                                                            monkeypatch):
    from distributed import Client, LocalCluster
    graphs_tmp = tmp_path / "tmp"  # the workers' session graphs: which processes are theirs
    graphs_tmp.mkdir()
    monkeypatch.setenv("TMPDIR", str(graphs_tmp))
    runs = 6
    graph_settings = settings_for(None, runs, ("pid",), 11, True, 3.0)
    local = tmp_path / "local"
    run_montecarlo(settings_for(None, runs, ("pid",), 11, False, 3.0), local,
                   InProcessPool(1), progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        out, errors = tmp_path / "dask", []

        def study():
            try:
                run_montecarlo(graph_settings, out,
                               DaskEngine(2, address=cluster.scheduler_address),
                               progress=False)
            except BaseException as err:  # reported below
                errors.append(err)

        thread = threading.Thread(target=study, daemon=True)
        thread.start()
        csv_path = out / "runs.csv"
        assert wait_for(lambda: not thread.is_alive() or (
            csv_path.exists() and len(csv_path.read_text().splitlines()) >= 2), 300, 0.1)
        assert thread.is_alive(), errors  # a row is in and the study still runs
        pids = client.run(os.getpid)  # {worker address: pid}
        victim = sorted(pids.values())[0]
        os.kill(victim, signal.SIGKILL)  # mid-run: its graph goes with it (parent-death signal)
        thread.join(timeout=600)
        assert not thread.is_alive() and not errors, errors
    got = rows(out)
    assert len(got) == runs and len({r[:2] for r in got}) == runs  # none lost, none twice
    same(got, rows(local))
    assert_no_graph_left(graphs_tmp)  # the killed worker's nodes got SIGTERM, the rest stopped
    clean_stale_shm()  # what the killed worker's own participant left
