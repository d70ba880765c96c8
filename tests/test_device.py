"""Devices: the CPU by default; the same kernels on a CUDA device where one exists; threads."""

import numpy as np
import pytest
import warp as wp

from dersim.cases import CASES
from dersim.options import SceneOptions
from dersim.rod.model import RodModel
from dersim.solvers import solve, solve_batch

HAS_CUDA = wp.get_cuda_device_count() > 0
needs_cuda = pytest.mark.skipif(not HAS_CUDA, reason="no CUDA device on this machine (CPU-only Warp)")


def test_the_default_device_is_the_cpu():
    # Even where a GPU exists: one thread per rod makes the CPU the faster place for few rods.
    assert RodModel.build([SceneOptions().scene()], 12).device.is_cpu


def test_a_missing_cuda_device_is_refused_with_one_line():
    # cuda:0 where there is no GPU, the device after the last one where there are GPUs.
    count = wp.get_cuda_device_count()
    with pytest.raises(ValueError, match="no CUDA device" if count == 0 else "device must be"):
        solve(SceneOptions().scene(), 12, device=f"cuda:{count}")


def test_a_threaded_batch_gives_the_same_rows():
    # Two threads each launch their own half: the equilibria are the same numbers.
    scenes = [CASES["cattail"].scene(twist_deg=float(t), psi0_deg=float(p)) for t in (0, 120) for p in range(0, 181, 20)]
    one = solve_batch(scenes, 40)
    two = solve_batch(scenes, 40, threads=2)
    for a, b in zip(one, two):
        assert a.root_bending_moment == b.root_bending_moment and np.array_equal(a.tip, b.tip)
        assert a.stable == b.stable
    # Two halves of one scene, one from the straight rod and one warm-started elsewhere: each thread
    # solves on a model of its own (a model keeps its solvers' buffers, which two threads must not
    # share), so the halves cannot write into each other's.
    same = [scenes[3]] * 32
    starts = [None] * 16 + [one[12]] * 16
    serial, threaded = solve_batch(same, 40, initial=starts), solve_batch(same, 40, initial=starts, threads=2)
    for a, b in zip(serial, threaded):
        assert a.iterations == b.iterations and a.root_bending_moment == b.root_bending_moment


@needs_cuda
@pytest.mark.parametrize("method", ["dr", "newton"])
def test_cuda_gives_the_cpu_equilibrium(method):
    # The same kernels on the GPU: the same discrete equilibrium to the tolerance (float64 both).
    scene = SceneOptions().scene()
    cpu = solve(scene, 50, method=method, tol=1e-10, device="cpu")
    gpu = solve(scene, 50, method=method, tol=1e-10, device="cuda:0")
    assert gpu.converged and gpu.stable == cpu.stable
    assert abs(gpu.root_bending_moment - cpu.root_bending_moment) < 1e-8 * cpu.root_bending_moment
    assert np.max(np.abs(gpu.tip - cpu.tip)) < 1e-8


@needs_cuda
def test_cuda_batch_and_continuation():
    from dersim import LoadBody, RodParams, Scene
    from dersim.branch import continuation

    scenes = [CASES["eelgrass"].scene(twist_deg=float(t)) for t in range(0, 360, 60)]
    cpu = solve_batch(scenes, 40, device="cpu")
    gpu = solve_batch(scenes, 40, device="cuda:0")
    for a, b in zip(cpu, gpu):
        assert abs(a.root_bending_moment - b.root_bending_moment) < 1e-6 * a.root_bending_moment
    column = Scene(RodParams(lam=0.25, eta=1.0), 0.0, (LoadBody.weight(0.0),))
    on = [continuation(column, "W", -12.0, n=40, device=d, ds_max=2.0) for d in ("cpu", "cuda:0")]
    # the first branch point (Greenhill's, discrete at N = 40) located alike, to the location tolerance
    assert abs(on[0].events[0].value - on[1].events[0].value) < 1e-7
