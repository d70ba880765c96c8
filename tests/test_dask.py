"""Sweeps on a Dask cluster: the same rows as in-process, and nothing lost when a worker dies."""

import csv
import os
import signal
import threading
import time

import pytest

distributed = pytest.importorskip("distributed")

from dersim.cases import get_case  # noqa: E402
from dersim.sweep import run_sweep  # noqa: E402

AXES = {"twist_deg": [0.0, 90.0, 180.0, 270.0, 360.0, 450.0], "psi0_deg": [0.0, 30.0, 60.0, 90.0]}


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def _key(r):
    return (float(r["twist_deg"]), float(r["psi0_deg"]))


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  silence_logs=40) as c:
        yield c


def test_local_cluster_gives_the_in_process_rows(tmp_path, cluster):
    case = get_case("weightless-rod")
    here, there = tmp_path / "here.csv", tmp_path / "there.csv"
    run_sweep(case, AXES, n=24, method="dr", tol=1e-7, out=str(here), chunk_lines=1)
    counts = run_sweep(case, AXES, n=24, method="dr", tol=1e-7, out=str(there), chunk_lines=1,
                       scheduler=cluster.scheduler_address)
    assert counts["written"] == 24
    # Chunks are pure: every field, residuals and iterations included, is the same.
    assert sorted(_rows(there), key=_key) == sorted(_rows(here), key=_key)


def test_local_k_starts_and_stops_its_own_cluster(tmp_path):
    case = get_case("weightless-rod")
    out = tmp_path / "local.csv"
    counts = run_sweep(case, {"twist_deg": [0.0, 180.0], "psi0_deg": [0.0, 45.0]}, n=24, method="dr", tol=1e-7,
                       out=str(out), chunk_lines=1, scheduler="local:1")
    assert counts["written"] == 4 and len(_rows(out)) == 4


def test_a_killed_worker_loses_nothing_and_repeats_nothing(tmp_path, cluster):
    """A worker process is killed while chunks are in flight; the scheduler computes its chunks
    again on a worker that lives (the nanny restarts the dead one), and every row is written once."""
    case = get_case("weightless-rod")
    axes = {"twist_deg": [30.0 * k for k in range(24)], "psi0_deg": [0.0, 30.0, 60.0, 90.0]}
    out = tmp_path / "killed.csv"
    client = distributed.Client(cluster.scheduler_address)
    killed = []

    def kill_one():
        deadline = time.time() + 120
        while time.time() < deadline:
            if out.exists() and len(out.read_text().splitlines()) >= 5:
                pids = client.run(os.getpid)
                pid = sorted(pids.values())[0]
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                return
            time.sleep(0.01)

    thread = threading.Thread(target=kill_one)
    thread.start()
    try:
        counts = run_sweep(case, axes, n=24, method="dr", tol=1e-7, out=str(out), chunk_lines=1,
                           scheduler=cluster.scheduler_address)
    finally:
        thread.join()
        client.close()
    assert killed, "the sweep ended before a worker could be killed"
    rows = _rows(out)
    keys = [_key(r) for r in rows]
    assert counts["written"] == len(keys) == len(set(keys)) == 24 * 4
    assert all(r["converged"] == "True" for r in rows)
    reference = tmp_path / "reference.csv"
    run_sweep(case, axes, n=24, method="dr", tol=1e-7, out=str(reference), chunk_lines=1)
    assert sorted(rows, key=_key) == sorted(_rows(reference), key=_key)


def test_bad_scheduler_is_one_line(tmp_path):
    from dersim.cli import main

    out = str(tmp_path / "x.csv")
    assert main(["sweep", "--case", "cattail", "--n", "24", "--scheduler", "local:0", "--out", out]) == 2
    assert main(["sweep", "--case", "cattail", "--n", "24", "--scheduler", "nonsense", "--out", out]) == 2
    assert main(["sweep", "--case", "cattail", "--n", "24", "--scheduler", "tcp://127.0.0.1:1", "--out", out]) == 2


def test_ctrl_c_stops_a_local_cluster_sweep_in_one_line(tmp_path):
    """Ctrl-C reaches every process of the terminal's group, the cluster's workers too: each of
    them printed its own ``KeyboardInterrupt`` traceback after the sweep's line. Started with the
    signal ignored, they leave it to the sweep, which stops the cluster and says what is on disk."""
    import subprocess
    import sys

    out = tmp_path / "interrupted.csv"
    command = [sys.executable, "-m", "dersim.cli", "sweep", "--case", "weightless-rod", "--twist-deg", "0:690:30",
               "--psi0-deg", "0:90:10", "--n", "24", "--chunk-twists", "1", "--tol", "1e-7", "--scheduler", "local:2",
               "--out", str(out)]
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if out.exists() and len(out.read_text().splitlines()) >= 2:
            os.killpg(proc.pid, signal.SIGINT)
            break
        time.sleep(0.01)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    kept = len(_rows(out))
    assert 0 < kept < 240
    said = [line for line in stderr.splitlines() if line.strip()]
    assert said == [f"dersim: interrupted; {kept} of the 240 rows are in {out}: the same command again resumes the sweep"]


def test_a_worker_the_cluster_restarts_ignores_ctrl_c_too(tmp_path):
    """The first workers of a ``local:K`` cluster inherit the ignored SIGINT; one that replaces a dead
    worker does not, and gets it from the sweep's worker plugin. A chunk kills its worker once (a
    marker file says it did); every chunk, those on the replacement included, runs with SIGINT
    ignored."""
    from dersim.sweep import dask_results

    marker = str(tmp_path / "killed")

    def run(chunk):
        import os
        import signal
        import time

        if chunk == 0 and not os.path.exists(marker):
            with open(marker, "w") as fh:
                fh.write(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        time.sleep(0.3)
        return os.getpid(), signal.getsignal(signal.SIGINT) is signal.SIG_IGN

    got = list(dask_results(list(range(12)), run, "local:2"))
    assert os.path.exists(marker) and len(got) == 12
    assert all(ignored for _, ignored in got), got
    killed = int(open(marker).read())
    assert len({pid for pid, _ in got} - {killed}) == 2  # the worker that lived and its new neighbour
