"""A quiet quick start: no harmless warnings from Warp or VTK on a machine without a GPU or a display,
and one line, not a crash, where nothing can draw off screen."""

import os
import subprocess
import sys

import pytest

from dersim import CUDA_DRIVER_MISSING, drop_harmless_warp_lines
from dersim import render

VTK_NO_X = "bad X server connection"


def _bare_env():
    """The environment of a headless CPU-only machine: no display, no CUDA device picked, and no
    choices made for VTK or Warp's verbosity."""
    env = dict(os.environ)
    for name in ("DISPLAY", "WAYLAND_DISPLAY", "CUDA_VISIBLE_DEVICES", render.OPENGL_WINDOW, "DERSIM_WARP_VERBOSE"):
        env.pop(name, None)
    return env


@pytest.fixture(autouse=True)
def _keep_vtk_window_choice():
    """``choose_offscreen_backend`` writes ``os.environ`` itself; the probes here pretend other
    machines, so the process's own choice is put back after each test (a later render would
    otherwise ask VTK for a window this machine cannot make, and VTK crashes)."""
    saved = os.environ.get(render.OPENGL_WINDOW)
    yield
    if saved is None:
        os.environ.pop(render.OPENGL_WINDOW, None)
    else:
        os.environ[render.OPENGL_WINDOW] = saved


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the headless case is Linux's")
def test_the_quick_start_says_nothing_it_need_not(tmp_path):
    # N = 12: the smallest N that resolves the default scene's 360 deg of twist (30 deg per edge).
    png = tmp_path / "x.png"
    out = subprocess.run([sys.executable, "-m", "dersim.cli", "solve", "--n", "12", "--render", str(png)],
                         capture_output=True, text=True, timeout=600, env=_bare_env())
    said = out.stdout + out.stderr
    assert CUDA_DRIVER_MISSING not in said  # no CUDA device was asked for
    assert VTK_NO_X not in said  # no display was expected: VTK is sent to EGL or OSMesa
    if render._egl_works() or render._osmesa_loads():
        assert out.returncode == 0, said
        assert png.stat().st_size > 10_000  # a real picture, 1024 x 768
        assert "WARN" not in out.stderr, out.stderr
    else:  # nothing can draw here: the solve's result, then one line saying what to install
        assert out.returncode == 1 and "root bending moment" in out.stdout
        lines = [line for line in out.stderr.splitlines() if line.strip()]
        assert lines == [f"dersim: error: {render.NO_BACKEND}"], out.stderr
        assert not png.exists()


def test_only_the_missing_driver_line_is_dropped():
    """Warp's other start-up messages (real errors) pass through."""
    text = (f"{CUDA_DRIVER_MISSING}. GPU execution will not be available.\n"
            "Warp CUDA error: Failed to get function cuGetProcAddress\n"
            "something else\n")
    assert drop_harmless_warp_lines(text) == "Warp CUDA error: Failed to get function cuGetProcAddress\nsomething else\n"


def test_without_any_off_screen_backend_render_says_what_to_install(monkeypatch, tmp_path):
    """Where neither EGL nor OSMesa works and there is no display, VTK would crash the process
    (a segmentation fault, measured); dersim refuses first, with one line."""
    monkeypatch.setattr(sys, "platform", "linux")
    for name in ("DISPLAY", "WAYLAND_DISPLAY", render.OPENGL_WINDOW):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(render, "_egl_works", lambda: False)
    monkeypatch.setattr(render, "_osmesa_loads", lambda: False)
    with pytest.raises(RuntimeError) as info:
        render.choose_offscreen_backend()
    said = str(info.value)
    assert "\n" not in said and "EGL" in said and "OSMesa" in said and "xvfb-run" in said
    assert render.OPENGL_WINDOW not in os.environ
    # OSMesa alone is enough; EGL is preferred where both work.
    monkeypatch.setattr(render, "_osmesa_loads", lambda: True)
    assert render.choose_offscreen_backend() == "vtkOSOpenGLRenderWindow"
    monkeypatch.delenv(render.OPENGL_WINDOW)
    monkeypatch.setattr(render, "_egl_works", lambda: True)
    assert render.choose_offscreen_backend() == "vtkEGLRenderWindow"


def test_a_display_or_a_choice_of_the_user_is_left_alone(monkeypatch):
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setattr(render, "_egl_works", lambda: pytest.fail("no probe where VTK's own choice stands"))
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.delenv(render.OPENGL_WINDOW, raising=False)
    assert render.choose_offscreen_backend() is None and render.OPENGL_WINDOW not in os.environ
    monkeypatch.delenv("DISPLAY")
    monkeypatch.setenv(render.OPENGL_WINDOW, "vtkOSOpenGLRenderWindow")
    assert render.choose_offscreen_backend() is None
    assert os.environ[render.OPENGL_WINDOW] == "vtkOSOpenGLRenderWindow"
