"""Sweeps: rows for every point, durable appends, and resuming after a kill."""

import csv
import math
import os
import signal
import subprocess
import sys
import time

import pytest

from dersim.sweep import parse_range

ARGS = ["sweep", "--case", "weightless-rod", "--twist-deg", "0:330:30", "--psi0-deg", "0:90:10", "--n", "24",
        "--chunk-twists", "1", "--tol", "1e-7"]
POINTS = 12 * 10  # twists x incidences


def _sweep(out, *extra, wait=True):
    cmd = [sys.executable, "-m", "dersim.cli", *ARGS, "--out", str(out), *extra]
    if wait:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_parse_range():
    assert parse_range("0:720:30", "x") == [30.0 * k for k in range(25)]
    assert parse_range("0,45,90", "x") == [0.0, 45.0, 90.0]
    # Upright plants have W < 0: negative ranges, and descending ones with a negative step.
    assert parse_range("-25:-5:5", "x") == [-25.0, -20.0, -15.0, -10.0, -5.0]
    assert parse_range("-5:-25:-5", "x") == [-5.0, -10.0, -15.0, -20.0, -25.0]
    assert parse_range("3:3:-1", "x") == [3.0]  # A = B: one value, whichever way the step points
    # A grid through zero has 0, never -0 (a row would say "-0" and not match "0" on resume).
    assert all(math.copysign(1.0, v) > 0 for v in parse_range("0.3:-0.3:-0.1", "x") if v == 0.0)
    # A zero step, a step pointing away from B, and what is not a range are refused with one line.
    for bad in ["0:10:0", "5:1:1", "1:5:-1", "-5:-25:5", "a:b:c", "1:2", "nan", "1:inf:1", ""]:
        with pytest.raises(ValueError, match="x must be A:B:STEP with a non-zero STEP") as info:
            parse_range(bad, "x")
        assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match="more than the 100000 an axis may have"):
        parse_range("0:1:1e-9", "x")  # a typo in STEP, not a grid of a billion points


def test_negative_and_descending_axes_on_the_command_line(tmp_path):
    """``--W -3:-1:1`` after the option without ``=`` (argparse alone takes it for an option), and a
    descending ``--W=-1:-3:-1``: the rows hold those weights, in the order given."""
    common = ["--case", "weightless-rod", "--twist-deg", "0", "--psi0-deg", "0,90", "--n", "24"]
    up = _cli("sweep", *common, "--W", "-3:-1:1", "--out", str(tmp_path / "up.csv"))
    assert up.returncode == 0, up.stderr
    assert [r["W"] for r in _rows(tmp_path / "up.csv")] == ["-3", "-3", "-2", "-2", "-1", "-1"]
    down = _cli("sweep", *common, "--W=-1:-3:-1", "--out", str(tmp_path / "down.csv"))
    assert down.returncode == 0, down.stderr
    assert [r["W"] for r in _rows(tmp_path / "down.csv")] == ["-1", "-1", "-2", "-2", "-3", "-3"]
    # The same weights in either order are the same equilibria.
    mbar = lambda name: sorted((r["W"], r["psi0_deg"], r["Mbar"]) for r in _rows(tmp_path / name))  # noqa: E731
    assert mbar("up.csv") == mbar("down.csv")
    # Negative values of every other axis option, as lists and as ranges, without "=".
    other = _cli("sweep", "--case", "weightless-rod", "--twist-deg", "-30:-60:-30", "--psi0-deg", "-45,-90",
                 "--cauchy", "5", "--lam", "0.16", "--eta", "1.25", "--n", "24", "--out", str(tmp_path / "o.csv"))
    assert other.returncode == 0, other.stderr
    assert {(r["twist_deg"], r["psi0_deg"]) for r in _rows(tmp_path / "o.csv")} == {
        (t, p) for t in ("-30", "-60") for p in ("-45", "-90")}
    # A step that points away from B: one line naming the option, exit code 2, nothing written.
    bad = _cli("sweep", *common, "--W", "-1:-3:1", "--out", str(tmp_path / "bad.csv"))
    lines = [line for line in bad.stderr.splitlines() if line.strip()]
    assert bad.returncode == 2 and len(lines) == 1 and "--W must be A:B:STEP" in lines[0], bad.stderr
    assert not (tmp_path / "bad.csv").exists()


def test_a_second_writer_is_refused_while_the_first_holds_the_lock(tmp_path):
    """Two sweeps appending to one CSV would write points twice: while one holds ``FILE.lock``, a
    second (from the API or the command line) is refused with one line naming the file and the
    holder's PID, and the file is left as it was."""
    from dersim.cases import get_case
    from dersim.sweep import OutputLock, lock_path, run_sweep

    out = tmp_path / "held.csv"
    axes = {"twist_deg": [0.0, 90.0], "psi0_deg": [0.0, 45.0]}
    with OutputLock(str(out)):
        with pytest.raises(ValueError) as info:
            run_sweep(get_case("weightless-rod"), axes, n=24, method="dr", tol=1e-7, out=str(out))
        said = str(info.value)
        assert str(out) in said and f"PID {os.getpid()}" in said and lock_path(str(out)) in said
        res = _cli("sweep", "--case", "weightless-rod", "--twist-deg", "0,90", "--psi0-deg", "0,45", "--n", "24",
                   "--out", str(out))
        lines = [line for line in res.stderr.splitlines() if line.strip()]
        assert res.returncode == 2 and len(lines) == 1, res.stderr
        assert "being written by another sweep" in lines[0] and f"PID {os.getpid()}" in lines[0]
        assert not out.exists()  # refused before it touched anything
    # Released: the same call now runs.
    counts = run_sweep(get_case("weightless-rod"), axes, n=24, method="dr", tol=1e-7, out=str(out))
    assert counts["written"] == 4 and len(_rows(out)) == 4


def test_the_lock_of_a_dead_sweep_does_not_hold(tmp_path):
    """Another process holds the lock: the CLI is refused with that process's PID; once it is
    killed (SIGKILL: no clean-up of its own), the kernel has dropped its lock and the sweep runs."""
    out = tmp_path / "dead.csv"
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time\n"
        "from dersim.sweep import OutputLock\n"
        f"OutputLock({str(out)!r}).__enter__()\n"
        "print('held', flush=True)\n"
        "time.sleep(600)\n")], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        args = ["sweep", "--case", "weightless-rod", "--twist-deg", "0,90", "--psi0-deg", "0,45", "--n", "24",
                "--out", str(out)]
        refused = _cli(*args)
        assert refused.returncode == 2 and f"PID {holder.pid}" in refused.stderr, refused.stderr
    finally:
        holder.kill()
        holder.wait()
    done = _cli(*args)
    assert done.returncode == 0, done.stderr
    assert len(_rows(out)) == 4


def test_a_forked_worker_does_not_keep_the_lock(tmp_path):
    """A pool's workers are forked from the sweep and inherit its descriptors; each closes its
    copy of the lock, so the lock ends with the sweep even while a worker lives on."""
    from dersim.sweep import OutputLock

    out = str(tmp_path / "fork.csv")
    lock = OutputLock(out).__enter__()
    read, write = os.pipe()
    ready_read, ready_write = os.pipe()
    child = os.fork()
    if child == 0:  # the worker: running (past fork's hooks), it outlives the sweep's lock
        os.close(write)
        os.write(ready_write, b"r")
        os.read(read, 1)
        os._exit(0)  # without Python's clean-up
    os.close(read)
    try:
        assert os.read(ready_read, 1) == b"r"
        lock.__exit__(None, None, None)
        with OutputLock(out):  # would raise ValueError if the living child still held it
            pass
    finally:
        os.write(write, b"x")
        for fd in (write, ready_read, ready_write):
            os.close(fd)
        os.waitpid(child, 0)


def test_a_pool_sweep_returns_with_its_workers_gone(tmp_path):
    """A sweep on a pool waits for its idle workers to exit before it returns. A pool left to the
    interpreter's exit races the exit's own clean-up (CPython's ``shutdown(wait=False)`` issue
    83279), which then prints a traceback after the sweep's last line."""
    import concurrent.futures.process as cfp
    import multiprocessing
    import threading

    from dersim.cases import get_case
    from dersim.sweep import run_sweep

    out = str(tmp_path / "pool.csv")
    counts = run_sweep(get_case("weightless-rod"), {"twist_deg": [0.0, 90.0], "psi0_deg": [0.0, 45.0]}, n=16,
                       method="dr", tol=1e-6, out=out, workers=2)
    assert counts["written"] == 4
    assert multiprocessing.active_children() == []
    assert not [t for t in threading.enumerate() if isinstance(t, cfp._ExecutorManagerThread) and t.is_alive()]


def test_a_pool_has_no_more_workers_than_chunks(tmp_path, monkeypatch):
    """``workers=64`` for a sweep of two chunks forks two processes: Python's pool forks all of its
    workers at its first chunk, so the other 62 were forked (and their memory copied) for nothing."""
    from dersim import sweep
    from dersim.cases import get_case

    sizes = []
    real = sweep.worker_pool
    monkeypatch.setattr(sweep, "worker_pool", lambda workers: sizes.append(workers) or real(workers))
    counts = sweep.run_sweep(get_case("weightless-rod"), {"twist_deg": [0.0, 90.0], "psi0_deg": [0.0, 45.0]}, n=16,
                             method="dr", tol=1e-6, out=str(tmp_path / "many.csv"), workers=64, chunk_lines=1)
    assert counts["written"] == 4 and sizes == [2]


def test_sweep_kill_and_resume_equals_uninterrupted(tmp_path):
    full = tmp_path / "full.csv"
    out = _sweep(full)
    assert out.returncode == 0, out.stderr
    rows = _rows(full)
    assert len(rows) == POINTS
    assert all(r["converged"] == "True" for r in rows)
    # A warm-started sweep point is the same equilibrium as a cold, direct solve of that point.
    from dersim.cases import get_case
    from dersim.solvers import solve
    from dersim.options import SceneOptions
    from dersim.sweep import SweepPoint, scene_for

    point = SweepPoint.of(twist_deg=90.0, psi0_deg=40.0)
    direct = solve(scene_for(SceneOptions(case=get_case("weightless-rod")), point), 24, tol=1e-7)
    row = next(r for r in rows if r["twist_deg"] == "90" and r["psi0_deg"] == "40")
    assert float(row["Mbar"]) == pytest.approx(direct.root_bending_moment, rel=1e-6)

    # Kill a second run part way (after its first chunk is on disk), then resume it.
    part = tmp_path / "part.csv"
    proc = _sweep(part, wait=False)
    deadline = time.time() + 300
    while time.time() < deadline:
        if part.exists() and len(part.read_text().splitlines()) >= 4:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    kept = len(_rows(part))
    assert 3 <= kept < POINTS  # interrupted with finished rows kept
    out = _sweep(part)
    assert out.returncode == 0, out.stderr
    assert f"{kept} already in" in out.stdout
    key = lambda r: (float(r["twist_deg"]), float(r["psi0_deg"]))  # noqa: E731
    resumed = sorted(_rows(part), key=key)
    assert len(resumed) == POINTS
    assert resumed == sorted(rows, key=key)  # every field identical, residuals and iterations too


def test_torn_last_line_is_dropped_on_resume(tmp_path):
    out_path = tmp_path / "torn.csv"
    assert _sweep(out_path).returncode == 0
    data = out_path.read_bytes()
    lines = data.splitlines(keepends=True)
    out_path.write_bytes(b"".join(lines[:-1]) + lines[-1][: len(lines[-1]) // 2])  # a half-written row
    out = _sweep(out_path)
    assert out.returncode == 0, out.stderr
    assert out_path.read_bytes().count(b"\n") == POINTS + 1
    assert "1 rows written" in out.stdout


def test_accuracy_sweep_rows_carry_estimates_that_hold_against_the_bvp(tmp_path):
    # The knob on a sweep: N is picked at the grid's corners and every row carries its own
    # Richardson estimate (a second solve at N / 2). The cattail leaf was not used to tune the
    # knob (docs/benchmarks.md); its rows must meet the promise against the BVP.
    from dersim.solvers.bvp import solve_bvp
    from dersim.cases import get_case
    from dersim.solvers.accuracy import relative_change
    from dersim.options import SceneOptions
    from dersim.sweep import SweepPoint, run_sweep, scene_for

    case = get_case("cattail")
    out = tmp_path / "acc.csv"
    accuracy = 2e-3
    axes = {"twist_deg": [120.0, 480.0], "psi0_deg": [30.0, 60.0]}
    counts = run_sweep(case, axes, accuracy=accuracy, method="dr", tol=1e-6, out=str(out), chunk_lines=2)
    rows = _rows(out)
    assert len(rows) == 4 and counts["n"] >= 48
    for row in rows:
        assert row["converged"] == "True" and row["accuracy"] == "0.002"
        est = float(row["error_estimate"])
        assert est <= accuracy / 2  # the margin the knob keeps (solvers.accuracy.ACCURACY_MARGIN)
        point = SweepPoint.of(twist_deg=float(row["twist_deg"]), psi0_deg=float(row["psi0_deg"]))
        ref = solve_bvp(scene_for(SceneOptions(case=case), point), tol=1e-8)
        err = max(relative_change(float(row["Mbar"]), ref.root_bending_moment),
                  relative_change(float(row["D"]), ref.drag))
        assert err <= accuracy
    # Resumed with the same accuracy, nothing is solved again.
    again = run_sweep(case, axes, accuracy=accuracy, method="dr", tol=1e-6, out=str(out), chunk_lines=2)
    assert again["written"] == 0 and again["skipped"] == 4


def test_a_row_is_refined_at_the_first_n_of_the_ladder_at_or_above_its_ask():
    # Rows of a chunk that ask for nearby N share one batch: each row's N is the first of the fixed
    # ladder nested(n 1.25^k) at or above what its estimate asks, so it is never coarser than asked,
    # at most one ladder step finer, and depends on that row alone.
    from dersim.solvers.ladder import nested
    from dersim.sweep import REFINE_SPREAD, refine_resolution

    ladder = [refine_resolution(128, a) for a in (129, 160, 161, 170, 200, 208, 209, 260)]
    assert ladder == [160, 160, 208, 208, 208, 208, 256, 320]
    for ask in range(85, 2000, 7):
        m = refine_resolution(84, ask)
        assert ask <= m <= nested(int(REFINE_SPREAD * nested(ask)) + 1) and m == nested(m)
    assert len({refine_resolution(84, ask) for ask in range(100, 125)}) <= 2


def test_rows_refined_together_meet_the_accuracy_against_the_bvp():
    # Rows whose estimate at the chunk's N misses the accuracy are solved again, finer, from their
    # own equilibria (batched by _refine_groups). At N = 84 three rows of these two weightless-rod
    # lines miss 1e-3; each refined row must carry an estimate within the margin and meet the
    # accuracy against the BVP.
    from dersim.solvers.bvp import solve_bvp
    from dersim.solvers.accuracy import relative_change
    from dersim.options import SceneOptions
    from dersim.sweep import SweepPoint, scene_for, solve_chunk

    opts = SceneOptions(case="weightless-rod")
    points = [SweepPoint.of(twist_deg=t, psi0_deg=p) for t in (90.0, 120.0) for p in (30.0, 45.0, 60.0)]
    accuracy = 1e-3
    rows = solve_chunk(opts, points, 84, "dr", 1e-6, accuracy=accuracy)
    refined = [r for r in rows if "refined from n = 84" in r["reason"]]
    assert len(refined) >= 2
    # A refined row's N comes from its own estimate alone: each line alone gives the same rows.
    assert rows == [row for k in (0, 3) for row in solve_chunk(opts, points[k:k + 3], 84, "dr", 1e-6, accuracy=accuracy)]
    for row in refined:
        assert row["converged"] == "True" and int(row["n"]) > 84
        assert float(row["error_estimate"]) <= accuracy / 2  # solvers.accuracy.ACCURACY_MARGIN
        point = SweepPoint.of(twist_deg=float(row["twist_deg"]), psi0_deg=float(row["psi0_deg"]))
        ref = solve_bvp(scene_for(opts, point), tol=1e-8)
        assert max(relative_change(float(row["Mbar"]), ref.root_bending_moment),
                   relative_change(float(row["D"]), ref.drag)) <= accuracy


def test_a_row_whose_refinement_misses_is_refined_again_from_it(monkeypatch):
    # At N = 24 the eelgrass estimates are outside their second-order range: this row's refinement
    # at the N its estimate asked (48) still misses 1e-3, and so does the next (76). Each round
    # starts from the last one's equilibrium, its estimate from the last two resolutions, never
    # again from the coarsest rod (solve_to_accuracy); the row must end within the margin and meet
    # the accuracy against the BVP.
    import dersim.sweep as sweep
    from dersim.solvers.bvp import solve_bvp
    from dersim.solvers.accuracy import relative_change
    from dersim.options import SceneOptions

    import dersim.solvers.accuracy as accuracy

    resolutions = []
    solve_batch = sweep.solve_batch
    record = lambda scenes, n, **kw: resolutions.append(n) or solve_batch(scenes, n, **kw)  # noqa: E731
    monkeypatch.setattr(sweep, "solve_batch", record)  # the chunk's solves and their companions
    monkeypatch.setattr(accuracy, "solve_batch", record)  # the refinements (accuracy.solve_grouped)
    monkeypatch.setattr(sweep, "solve_to_accuracy", None)  # called, it would fail the test
    opts = SceneOptions(case="eelgrass")
    point = sweep.SweepPoint.of(twist_deg=180.0, psi0_deg=45.0)
    accuracy = 1e-3
    (row,) = sweep.solve_chunk(opts, [point], 24, "dr", 1e-7, accuracy=accuracy)
    refined = resolutions[2:]  # after the chunk's own solve and its companion at N / 2
    assert resolutions[:2] == [24, 12] and len(refined) >= 2 and refined == sorted(set(refined))
    assert row["converged"] == "True" and row["n"] == str(refined[-1]) and "refined from n = 24" in row["reason"]
    assert float(row["error_estimate"]) <= accuracy / 2  # solvers.accuracy.ACCURACY_MARGIN
    ref = solve_bvp(sweep.scene_for(opts, point), tol=1e-7)
    assert max(relative_change(float(row["Mbar"]), ref.root_bending_moment),
               relative_change(float(row["D"]), ref.drag)) <= accuracy


def test_sweep_n_and_accuracy_exclusive(tmp_path):
    from dersim.cli import main

    out = str(tmp_path / "x.csv")
    with pytest.raises(SystemExit) as exc:
        main([*ARGS, "--accuracy", "1e-3", "--out", out])
    assert exc.value.code == 2
    assert main(["sweep", "--case", "cattail", "--accuracy", "0", "--out", out]) == 2
    assert main(["sweep", "--case", "cattail", "--accuracy", "1e-3", "--method", "bvp", "--out", out]) == 2


BIG = ["sweep", "--case", "weightless-rod", "--twist-deg", "0:690:30", "--psi0-deg", "0:90:10", "--n", "24",
       "--chunk-twists", "1", "--tol", "1e-7"]


def _children(pid):
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as fh:
            return [int(p) for p in fh.read().split()]
    except OSError:
        return []


def _state(pid):
    """A process's state letter (``R``, ``S``, ``Z`` ...) from ``/proc``; ``""`` once it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return ""


def test_a_worker_killed_mid_run_loses_nothing_and_repeats_nothing(tmp_path):
    # --workers 2: one worker process is killed while chunks are in flight. The pool breaks; the
    # sweep starts it again with the chunks not yet written, and every row is there exactly once,
    # with the numbers of an uninterrupted single-process run (chunks are deterministic).
    out = tmp_path / "killed.csv"
    proc = subprocess.Popen([sys.executable, "-m", "dersim.cli", *BIG, "--out", str(out), "--workers", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300
    killed = None
    while time.time() < deadline and killed is None:
        kids = _children(proc.pid)
        if len(kids) >= 2 and out.exists() and len(out.read_text().splitlines()) >= 2:
            killed = kids[-1]
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.01)
    stdout, stderr = proc.communicate(timeout=300)
    assert killed is not None and proc.returncode == 0, stderr
    assert "worker process died" in stderr
    rows = _rows(out)
    keys = [(r["twist_deg"], r["psi0_deg"]) for r in rows]
    assert len(keys) == 24 * 10 == len(set(keys))
    assert all(r["converged"] == "True" for r in rows)
    reference = tmp_path / "reference.csv"
    assert subprocess.run([sys.executable, "-m", "dersim.cli", *BIG, "--out", str(reference)],
                          capture_output=True, timeout=600).returncode == 0
    key = lambda r: (float(r["twist_deg"]), float(r["psi0_deg"]))  # noqa: E731
    assert sorted(rows, key=key) == sorted(_rows(reference), key=key)


def test_ctrl_c_stops_the_sweep_in_one_line_and_the_same_command_resumes_it(tmp_path):
    # Ctrl-C from a terminal reaches every process of the group: the sweep and its pool's workers.
    # The sweep stops its workers, says how many rows are on disk (exit code 130, no traceback), and
    # the same command again finishes with every row once, as an uninterrupted run gives them.
    out = tmp_path / "interrupted.csv"
    command = [sys.executable, "-m", "dersim.cli", *BIG, "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.time() + 300
    workers = []
    while time.time() < deadline and proc.poll() is None:
        if out.exists() and len(out.read_text().splitlines()) >= 2 and len(workers := _children(proc.pid)) >= 2:
            os.killpg(proc.pid, signal.SIGINT)
            break
        time.sleep(0.01)
    stdout, stderr = proc.communicate(timeout=60)
    assert len(workers) >= 2
    for pid in workers:  # stopped, not left running their chunks
        assert not os.path.exists(f"/proc/{pid}") or _state(pid) == "Z", pid
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    kept = len(_rows(out))
    said = [line for line in stderr.splitlines() if line.startswith("dersim:")]
    assert said == [f"dersim: interrupted; {kept} of the 240 rows are in {out}: the same command again resumes the sweep"]
    assert 0 < kept < 240
    again = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert f"{240 - kept} rows written, {kept} already in" in again.stdout
    reference = tmp_path / "reference.csv"
    assert subprocess.run([sys.executable, "-m", "dersim.cli", *BIG, "--out", str(reference)],
                          capture_output=True, timeout=600).returncode == 0
    key = lambda r: (float(r["twist_deg"]), float(r["psi0_deg"]))  # noqa: E731
    assert sorted(_rows(out), key=key) == sorted(_rows(reference), key=key)


def test_a_full_disk_stops_the_sweep_with_its_rows_kept(tmp_path, monkeypatch):
    # The third chunk's write fails half-way with ENOSPC, as on a full disk: run_sweep raises an
    # OSError that says what happened and what to do, the rows before it stay on disk, and the same
    # call again (space freed) drops the torn line and finishes with every row once.
    import errno

    from dersim import sweep
    from dersim.cases import get_case

    case = get_case("weightless-rod")
    axes = {"twist_deg": [0.0, 90.0, 180.0, 270.0], "psi0_deg": [0.0, 45.0, 90.0]}
    out = tmp_path / "full.csv"
    real = sweep._append
    calls = {"n": 0}

    def failing(fh, rows):
        calls["n"] += 1
        if calls["n"] == 3:
            fh.write("weightless-rod,180,0,30,0,1,1,24,dr,,5.")  # half a row reaches the disk
            fh.flush()
            raise OSError(errno.ENOSPC, "No space left on device")
        real(fh, rows)

    monkeypatch.setattr(sweep, "_append", failing)
    with pytest.raises(OSError) as info:
        sweep.run_sweep(case, axes, n=24, method="dr", tol=1e-7, out=str(out), chunk_lines=1)
    assert "No space left on device" in str(info.value) and "6 rows written before it are kept" in str(info.value)
    assert len(_rows(out)) == 6 + 1  # six whole rows and the torn one
    monkeypatch.setattr(sweep, "_append", real)
    counts = sweep.run_sweep(case, axes, n=24, method="dr", tol=1e-7, out=str(out), chunk_lines=1)
    assert counts["skipped"] == 6 and counts["written"] == 6
    rows = _rows(out)
    assert len(rows) == 12 == len({(r["twist_deg"], r["psi0_deg"]) for r in rows})
    assert all(r["converged"] == "True" for r in rows)


def test_a_resume_with_other_arguments_is_refused(tmp_path):
    out = tmp_path / "x.csv"
    small = ["sweep", "--case", "weightless-rod", "--twist-deg", "0,90", "--psi0-deg", "0,45", "--n", "24",
             "--out", str(out)]
    assert _cli(*small).returncode == 0
    before = out.read_bytes()
    for change in (["--n", "48"], ["--tol", "1e-8"], ["--method", "newton"]):
        args = list(small)
        if change[0] in args:
            args[args.index(change[0]) + 1] = change[1]
        else:
            args += change
        res = _cli(*args)
        lines = [line for line in res.stderr.splitlines() if line.strip() and "CUDA" not in line]
        assert res.returncode == 2 and len(lines) == 1 and "holds a sweep with" in lines[0], res.stderr
        assert change[0].lstrip("-") in lines[0]
        assert out.read_bytes() == before  # never mixed
    again = _cli(*small)  # the same arguments resume (here: nothing left to do)
    assert again.returncode == 0 and "4 already in" in again.stdout


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "dersim.cli", *args], capture_output=True, text=True, timeout=600)


def test_any_axis_without_a_case(tmp_path):
    """The issue's command: no --case, the rod and the loads given, four axes at once."""
    from dersim.options import SceneOptions
    from dersim.solvers import solve

    out = tmp_path / "x.csv"
    res = _cli("sweep", "--lam", "0.01", "--eta", "0.8", "--W", "-3", "--section", "ribbon", "--twist-deg", "0:360:90",
               "--psi0-deg", "0:90:45", "--cauchy", "10,30", "--out", str(out))
    assert res.returncode == 0, res.stderr
    rows = _rows(out)
    assert len(rows) == 5 * 3 * 2
    assert {(r["lam"], r["eta"], r["W"], r["case"]) for r in rows} == {("0.01", "0.8", "-3", "custom")}
    assert {r["cauchy"] for r in rows} == {"10", "30"} and all(r["converged"] == "True" for r in rows)
    # A row is the equilibrium of that scene solved on its own (W and the flow, nothing else).
    row = next(r for r in rows if r["twist_deg"] == "270" and r["psi0_deg"] == "45" and r["cauchy"] == "30")
    scene = SceneOptions(lam=0.01, eta=0.8, W=-3.0, section="ribbon", twist_deg=270.0, psi0_deg=45.0,
                         cauchy=30.0).scene()
    direct = solve(scene, 48, tol=1e-6)
    assert float(row["Mbar"]) == pytest.approx(direct.root_bending_moment, rel=1e-5)
    assert float(row["D"]) == pytest.approx(direct.drag, rel=1e-5)


def test_weight_and_stiffness_axes_over_a_case(tmp_path):
    from dersim.options import SceneOptions
    from dersim.solvers import solve

    out = tmp_path / "w.csv"
    res = _cli("sweep", "--case", "eelgrass", "--W", "10,20", "--lam", "0.0019,0.005", "--twist-deg", "0,180",
               "--psi0-deg", "0,30", "--n", "24", "--out", str(out))
    assert res.returncode == 0, res.stderr
    rows = _rows(out)
    assert len(rows) == 16 and {r["case"] for r in rows} == {"eelgrass"}
    assert {(r["W"], r["lam"]) for r in rows} == {(w, lam) for w in ("10", "20") for lam in ("0.0019", "0.005")}
    row = next(r for r in rows if r["W"] == "10" and r["lam"] == "0.005" and r["twist_deg"] == "180"
               and r["psi0_deg"] == "30")
    direct = solve(SceneOptions(case="eelgrass", W=10.0, lam=0.005, twist_deg=180.0, psi0_deg=30.0).scene(), 24)
    assert float(row["Mbar"]) == pytest.approx(direct.root_bending_moment, rel=1e-5)
    # The eelgrass case's flow stays (an explicit --W replaces only its weight).
    assert row["cauchy"] == "30" and float(row["D"]) > 0.0
    bad = _cli("sweep", "--case", "eelgrass", "--lam", "0,1", "--n", "24", "--out", str(tmp_path / "bad.csv"))
    assert bad.returncode == 2 and "lam" in bad.stderr


def test_warm_starts_that_do_not_settle_are_solved_again(tmp_path):
    """The untwisted flexible ribbon at C_Y = 40 and 76, warm-started along psi0, reaches psi0 = 115 deg
    on a branch with no stable state near: the relaxation there is still at a residual of 2.5e-4 and
    1.2e-5 after WARM_STEPS (measured; solve.WARM_STEPS). A warm start that has not settled after
    WARM_STEPS is relaxed again from the straight rod, and a push off an unstable state that does
    not settle is tried on the other side: every row converges, each in a bounded number of steps."""
    from dersim.options import SceneOptions
    from dersim.solvers.solve import WARM_STEPS
    from dersim.sweep import run_sweep

    out = tmp_path / "ribbon.csv"
    axes = {"twist_deg": [0.0, 10.0, 20.0, 30.0, 40.0], "psi0_deg": [5.0 * k for k in range(37)],
            "cauchy": [40.0, 76.0]}
    run_sweep(SceneOptions(case="flexible-ribbon"), axes, accuracy=1e-3, method="dr", tol=1e-6, out=str(out))
    rows = _rows(out)
    assert len(rows) == 5 * 37 * 2
    assert all(r["converged"] == "True" for r in rows), [(r["psi0_deg"], r["cauchy"]) for r in rows
                                                         if r["converged"] != "True"]
    assert max(int(r["iterations"]) for r in rows) < 10 * WARM_STEPS


def test_several_cases_in_one_sweep_give_the_rows_of_separate_sweeps(tmp_path):
    # The case is an axis: one run over two cases (one pool) writes, for each case, the rows a sweep
    # of that case alone writes (same N, same warm-start chains, so the same numbers).
    from dersim.cli import main

    grid_args = ["--twist-deg", "0,90", "--psi0-deg", "0:90:45", "--n", "24"]
    both = tmp_path / "both.csv"
    assert main(["sweep", "--case", "cattail,daffodil", *grid_args, "--out", str(both)]) == 0
    rows = list(csv.DictReader(open(both)))
    assert sorted({r["case"] for r in rows}) == ["cattail", "daffodil"] and len(rows) == 12
    for case in ("cattail", "daffodil"):
        alone = tmp_path / f"{case}.csv"
        assert main(["sweep", "--case", case, *grid_args, "--out", str(alone)]) == 0
        want = {(r["twist_deg"], r["psi0_deg"]): r["Mbar"] for r in csv.DictReader(open(alone))}
        got = {(r["twist_deg"], r["psi0_deg"]): r["Mbar"] for r in rows if r["case"] == case}
        assert got == want


def test_case_all_and_bad_case_lists(capsys):
    from dersim.cli import main, sweep_cases

    assert sweep_cases("all") == ["flexible-ribbon", "eelgrass", "cattail", "weightless-rod", "daffodil"]
    assert main(["sweep", "--case", "cattail,nope", "--out", "/tmp/never.csv"]) == 2
    assert "nope" in capsys.readouterr().err
    assert main(["sweep", "--case", "all,cattail", "--out", "/tmp/never.csv"]) == 2
    err = capsys.readouterr().err
    assert "--case all stands alone" in err and err.count("\n") == 1


def test_states_column_marks_the_points_with_two_stable_states(tmp_path):
    # The cattail at tau0 = 120 deg: its psi0 branch folds at 42.8 and 48.0 deg (docs/branches.md).
    # Along the warm-start chain from psi0 = 0 the sweep stays on the lower branch at 45 deg, where
    # the ramp from the straight rod reaches the upper one: two stable states there, one at 0 deg.
    from dersim.options import SceneOptions
    from dersim.sweep import run_sweep

    out = tmp_path / "cat.csv"
    run_sweep(SceneOptions(case="cattail"), {"twist_deg": [120.0], "psi0_deg": [0.0, 15.0, 30.0, 45.0]}, n=48,
              method="dr", tol=1e-6, out=str(out), states=True)
    rows = {float(r["psi0_deg"]): r for r in csv.DictReader(open(out))}
    assert rows[0.0]["states"] == "1" and rows[0.0]["Mbar_other"] == ""
    assert rows[45.0]["states"] == "2"
    low, high = sorted([float(rows[45.0]["Mbar"]), float(rows[45.0]["Mbar_other"])])
    assert low < 6.5 < 8.0 < high  # 6.1 and 8.3 at N = 76


def test_the_predicted_start_is_the_lagrange_extrapolation_of_the_neighbours():
    # Strains that are a quadratic in psi0 are predicted exactly from three neighbours (any
    # spacing); two give the line, one gives that neighbour itself (a plain warm start).
    import numpy as np

    from dersim.results import Result
    from dersim.rod.state import RodState
    from dersim.solvers.solve import WarmStart
    from dersim.sweep import predict

    a, b, c = (np.random.default_rng(k).normal(size=(8, 3)) for k in range(3))

    def at(psi):
        r = Result.__new__(Result)
        r.state = RodState(a + b * psi + c * psi**2)
        return (psi, r)

    chain = [at(40.0), at(25.0), at(5.0)]  # nearest first
    got = predict(chain, 55.0)
    assert isinstance(got, WarmStart) and got.neighbour is chain[0][1]
    assert np.allclose(got.state.q, a + b * 55.0 + c * 55.0**2, rtol=1e-12, atol=1e-9)
    line = predict(chain[:2], 55.0).state.q
    assert np.allclose(line, chain[0][1].state.q + (chain[0][1].state.q - chain[1][1].state.q) * 15.0 / 15.0)
    assert predict(chain[:1], 55.0) is chain[0][1] and predict([], 55.0) is None


def test_a_lines_scenes_are_its_first_scene_at_each_incidence():
    # The chunk builds a line's scene once and replaces its incidence: the same scenes as building
    # each point's from the options (the paper's lift and a weight among them).
    from dersim.options import SceneOptions
    from dersim.sweep import _line_scene, grid, scene_for

    for options in (SceneOptions(case="daffodil"), SceneOptions(case="eelgrass", lift="paper", W=-0.5)):
        cache = {}
        for p in grid({"twist_deg": [0.0, 270.0], "psi0_deg": [0.0, 15.0, 90.0, 165.0]}):
            assert _line_scene(cache, options, p.line, p) == scene_for(options, p)
        assert len(cache) == 2


def test_a_predicted_start_across_a_kink_falls_back_to_the_neighbour():
    # The untwisted cattail is its own mirror image about psi0 = 90 deg, so Mbar(90 + d) = Mbar(90 - d).
    # Its line has a kink at 90: the quadratic through 60, 75 and 90 aims past it, and from there the
    # relaxation is still at a residual of 1.5e-4 after 200 steps (measured at N = 48 and 152). The
    # predicted start has not settled after PREDICTED_STEPS, and 105 is relaxed from
    # 90's equilibrium instead: the mirror of 75, to the residual's accuracy (tol 1e-6, lowest
    # eigenvalue ~0.95: 1e-4 leaves room).
    from dersim.options import SceneOptions
    from dersim.cases import get_case
    from dersim.solvers.solve import PREDICTED_STEPS
    from dersim.sweep import SweepPoint, solve_chunk

    points = [SweepPoint.of(twist_deg=0.0, psi0_deg=15.0 * k) for k in range(13)]
    rows = solve_chunk(SceneOptions(case=get_case("cattail")), points, 48, "dr", 1e-6)
    mbar = {float(r["psi0_deg"]): float(r["Mbar"]) for r in rows}
    for d in (15.0, 30.0, 45.0, 60.0, 75.0, 90.0):
        assert abs(mbar[90.0 + d] - mbar[90.0 - d]) < 1e-4 * mbar[90.0 - d]
    at105 = next(r for r in rows if float(r["psi0_deg"]) == 105.0)
    assert f"predicted start had not settled after {PREDICTED_STEPS} steps" in at105["reason"]
    assert all(r["converged"] == "True" for r in rows)


def test_the_default_chunk_size_and_rows_that_do_not_depend_on_it(tmp_path):
    from dersim.cases import get_case
    from dersim.sweep import chunk_size, run_sweep

    # Up to 16 lines, fewer where each worker would get less than two chunks, evened over a case.
    assert chunk_size(25, 5, 2) == 13  # Fig. 5 in one command: 10 chunks of 13 and 12 lines
    assert chunk_size(25, 1, 2) == 7  # one case on two workers: 7, 7, 7, 4
    assert chunk_size(25) == 13 and chunk_size(3) == 3 and chunk_size(40, 1, 1) == 14
    assert chunk_size(2774, 1, 2) == 16 and chunk_size(1, 1, 8) == 1
    # A line's chain is the same in any chunk and a rod's solve does not depend on its batch.
    axes = {"twist_deg": [0.0, 90.0, 180.0], "psi0_deg": [0.0, 30.0, 60.0, 90.0]}
    case = get_case("weightless-rod")
    for size, name in ((1, "one.csv"), (None, "auto.csv")):
        run_sweep(case, axes, n=24, method="dr", tol=1e-7, out=str(tmp_path / name), chunk_lines=size)
    assert _rows(tmp_path / "one.csv") == _rows(tmp_path / "auto.csv")


def test_rows_do_not_depend_on_how_far_the_stability_checks_go(monkeypatch):
    import dersim.sweep as sweep
    from dersim.options import SceneOptions
    from dersim.solvers.stability import RITZ_RTOL

    # A sweep's checks stop at VERDICT_RTOL (its rows carry the verdict, not the eigenvalue). Where
    # the verdicts are those of the checks at RITZ_RTOL the rows are the same to the bit: the
    # relaxation never reads the eigenvalue, and an unstable state of N <= 400 is pushed along the
    # mode of its assembled stiffness. The untwisted line starts on the straight edge-on leaf,
    # which is unstable: its first row is an escape.
    opts = SceneOptions(case="cattail")
    pts = sweep.grid({"twist_deg": [0.0, 60.0], "psi0_deg": [90.0, 105.0, 120.0]})
    kept = {"verdict": {}, "full": {}}
    verdict = sweep.solve_chunk(opts, pts, 40, "dr", 1e-8, results=kept["verdict"])
    monkeypatch.setattr(sweep, "VERDICT_RTOL", RITZ_RTOL)
    full = sweep.solve_chunk(opts, pts, 40, "dr", 1e-8, results=kept["full"])
    assert "unstable" in verdict[0]["reason"] and not any("unstable" in r["reason"] for r in verdict[1:])
    assert verdict == full
    # ... in fewer Krylov steps (each Krylov verdict names its steps: "Arnoldi, K steps of 1 ...").
    steps = {k: sum(int(r.stability.method.split(" steps")[0].split()[-1]) for r in got.values()
                    if not r.stability.exact) for k, got in kept.items()}
    assert steps["verdict"] < steps["full"]
