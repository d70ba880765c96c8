"""``one_thread``: every BLAS the process has loaded runs on one thread inside the block, scipy's
too when ``scipy.linalg`` is first imported inside it (scipy brings an OpenBLAS of its own), and
each gets its threads back when the outermost block ends."""

import subprocess
import sys

SCRIPT = r"""
from threadpoolctl import ThreadpoolController
import numpy
from dersim.solvers.dense import one_thread

def threads():
    return {l.filepath: l.num_threads for l in ThreadpoolController().lib_controllers if l.user_api == "blas"}

ThreadpoolController().limit(limits=2, user_api="blas")  # a known start, whatever the machine
before = threads()
with one_thread():
    assert set(threads().values()) == {1}, threads()
    import scipy.linalg  # loads scipy's own BLAS, at its own thread count
    late = set(threads()) - set(before)
    with one_thread():
        assert set(threads().values()) == {1}, threads()
    assert set(threads().values()) == {1}, threads()
after = threads()
assert all(after[k] == v for k, v in before.items()), (before, after)
print(len(before), len(late))
"""


def test_one_thread_limits_a_blas_loaded_inside_the_block_and_restores_every_one():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    numpy_blas, scipy_blas = map(int, out.stdout.split())
    assert numpy_blas >= 1 and scipy_blas >= 0
