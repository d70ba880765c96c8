"""The kernels' first use: announced when they must be compiled, timed apart from the solve."""

import dersim.solvers.kernels as kernels
from dersim.options import SceneOptions
from dersim.solvers import solve


def test_compiling_is_announced_once_and_timed_as_its_own_stage(monkeypatch, capsys):
    # A kernel cache without dersim's modules (as on a fresh machine): prepare says so in one line
    # on stderr and the solve reports the time as its "kernels" stage; a second solve does neither.
    monkeypatch.setattr(kernels, "_READY", set())
    monkeypatch.setattr(kernels, "_cached", lambda module, device: False)
    first = solve(SceneOptions().scene(), 12)
    err = capsys.readouterr().err
    assert err.count(kernels.COMPILING) == 1
    assert [s.name for s in first.stages][0] == "kernels"
    second = solve(SceneOptions().scene(), 12)
    assert kernels.COMPILING not in capsys.readouterr().err
    assert "kernels" not in [s.name for s in second.stages]


def test_a_warm_cache_is_not_announced(monkeypatch, capsys):
    monkeypatch.setattr(kernels, "_READY", set())
    kernels.prepare()  # this test session has compiled them already
    assert kernels.COMPILING not in capsys.readouterr().err
