"""Off-screen pictures of an equilibrium (PyVista).

A thin layer over a :class:`~dersim.results.Result`: the centreline and frames become a ribbon
strip or a tube coloured by the total curvature ``k_t``, with the curvature nodes, the clamp and
the flow direction marked. The core package never imports this module; pyvista is imported inside
:func:`render_result` so that importing :mod:`dersim.render` costs nothing.

Conventions (docs/physics.md, "Frames"): flow along ``+X``, clamp at the origin, rod upright along
``+Z`` at rest, ``e_y`` along the ribbon's width.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from dersim import library_loads
from dersim.export import node_fields, positions
from dersim.params import Section

__all__ = ["render_result", "check_picture_path", "PICTURE_SUFFIXES", "default_camera", "ribbon_surface",
           "choose_offscreen_backend"]

# The picture formats PyVista writes, told by the path's suffix; PNG is the one the docs show.
PICTURE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def check_picture_path(path, option: str = "path") -> Path:
    """``path`` as an absolute ``Path`` (``~`` expanded, as PyVista would); ``ValueError`` naming
    ``option`` unless it ends in one of ``PICTURE_SUFFIXES`` (any case): PyVista picks the format
    by the suffix and refuses others, and to a path without one it added ``.png`` behind the
    caller's back."""
    path = Path(path).expanduser().absolute()
    if path.suffix.lower() not in PICTURE_SUFFIXES:
        raise ValueError(f"{option} must end in .png (or {', '.join(PICTURE_SUFFIXES[1:])}), got {str(path)!r}")
    return path

# Viewing direction of the default camera (from the focal point towards the eye): from the -Y
# side, so the downstream (+X) deflection lies across the picture, turned and raised enough that
# the ribbon's face and its twist are seen rather than its edge.
VIEW_DIRECTION = np.array([0.55, -1.0, 0.45])
VIEW_ANGLE_DEG = 30.0  # VTK's default; the camera distance below is derived from it
CMAP = "viridis"
BACKGROUND = "white"
NODE_COLOR = "red"


def ribbon_surface(positions: np.ndarray, frames: np.ndarray, width: float, thickness: float):
    """A closed strip of rectangular section following the material frames.

    Station ``i`` has the corners ``r_i +- (w/2) e_y +- (t/2) e_x``, so the strip's face turns
    with ``e_x`` and the twist shows.

    Parameters
    ----------
    positions : (P, 3) array
        Centreline points.
    frames : (P, 3, 3) array
        Frames at those points, rows ``e_x, e_y, e_z``.
    width, thickness : float or (P,) array
        Section size along ``e_y`` and ``e_x``, uniform or per station (a tapered ribbon).

    Returns
    -------
    pyvista.PolyData
        Four sides of quads between consecutive stations plus the two end caps; the points are
        ordered station by station, four per station, so point data can be given per station with
        ``numpy.repeat(values, 4)``.
    """
    import pyvista as pv

    positions = np.asarray(positions, dtype=float)
    frames = np.asarray(frames, dtype=float)
    p = positions.shape[0]
    ex, ey = frames[:, 0], frames[:, 1]
    hw = 0.5 * np.broadcast_to(np.asarray(width, dtype=float), (p,))[:, None]
    ht = 0.5 * np.broadcast_to(np.asarray(thickness, dtype=float), (p,))[:, None]
    # Corners in order around e_z (e_x, e_y, e_z right-handed), so the quads below face outward.
    corners = np.stack(
        [
            positions + ht * ex - hw * ey,
            positions + ht * ex + hw * ey,
            positions - ht * ex + hw * ey,
            positions - ht * ex - hw * ey,
        ],
        axis=1,
    )
    points = corners.reshape(-1, 3)
    i = np.arange(p - 1)[:, None]
    j = np.arange(4)[None, :]
    a = 4 * i + j
    b = 4 * i + (j + 1) % 4
    sides = np.stack([a, b, b + 4, a + 4], axis=-1).reshape(-1, 4)
    first = np.array([[3, 2, 1, 0]])
    last = 4 * (p - 1) + np.array([[0, 1, 2, 3]])
    quads = np.concatenate([sides, first, last])
    faces = np.column_stack([np.full(len(quads), 4), quads]).ravel()
    return pv.PolyData(points, faces=faces)


def default_camera(bounds) -> list[tuple[float, float, float]]:
    """The default camera for a scene with these bounds, as a pyvista ``camera_position``.

    The focal point is the centre of the bounding box, the view up is ``+Z`` and the eye lies
    along :data:`VIEW_DIRECTION` far enough for the box's bounding sphere to fit inside the view
    cone, so perspective never cuts anything off.
    The same bounds always give the same camera; pass one camera to every call to compare
    pictures of different results.

    Parameters
    ----------
    bounds : sequence of 6 floats
        ``(xmin, xmax, ymin, ymax, zmin, zmax)``.

    Returns
    -------
    list
        ``[position, focal_point, view_up]``.
    """
    b = np.asarray(bounds, dtype=float).reshape(3, 2)
    focal = b.mean(axis=1)
    radius = 0.5 * float(np.linalg.norm(b[:, 1] - b[:, 0]))
    distance = 1.02 * max(radius, 1e-6) / np.sin(np.radians(0.5 * VIEW_ANGLE_DEG))
    direction = VIEW_DIRECTION / np.linalg.norm(VIEW_DIRECTION)
    eye = focal + distance * direction
    return [tuple(eye), tuple(focal), (0.0, 0.0, 1.0)]


def _clim(values: np.ndarray, clim) -> tuple[float, float]:
    if clim is not None:
        lo, hi = (float(v) for v in clim)
        if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
            raise ValueError(f"clim must be two finite numbers, low < high, got {clim!r}")
        return lo, hi
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return 0.0, 1.0
    lo, hi = float(finite.min()), float(finite.max())
    if hi - lo <= 1e-12 * max(1.0, abs(hi)):
        # A uniform k_t (a straight rod, a circular arc) still needs a colour range to map into.
        lo, hi = (max(0.0, lo - 0.5) if lo >= 0.0 else lo - 0.5), hi + 0.5
    return lo, hi


def render_result(
    result,
    path,
    *,
    section="ribbon",
    width: float = 0.0635,
    thickness: float = 0.003,
    radius: float = 0.03,
    window_size=(1024, 768),
    camera=None,
    title: str | None = None,
    show_flow: bool = True,
    show_nodes: bool = True,
    clim=None,
) -> Path:
    """Render an equilibrium off-screen and save it as a PNG (or the format of ``path``'s suffix).

    Parameters
    ----------
    result : Result
    path : str or os.PathLike
        The picture to write: ``.png``, or another of ``PICTURE_SUFFIXES`` (``~`` expanded); parent folders are
        created. It is written beside its place and moved there whole, so an interrupted render
        leaves no partial picture.
    section : {"ribbon", "circular"} or Section
        ``"ribbon"`` draws a strip of ``width`` x ``thickness`` following the material frames
        (``e_y`` along the width); ``"circular"`` draws a tube of ``radius``.
    width, thickness : float
        Ribbon section in units of the rod length; the default width is the paper's ribbon,
        25.4 mm / 400 mm.
    radius : float
        Tube radius (circular section), in units of the rod length.
    window_size : (int, int)
        Picture size in pixels, width by height.
    camera : optional
        Anything pyvista's ``Plotter.camera_position`` accepts (``[eye, focal, up]`` or a name
        such as ``"xz"``); by default :func:`default_camera` of the scene's bounds.
    title : str, optional
        Text in the upper left corner.
    show_flow : bool
        Draw an arrow along ``+X`` labelled ``U`` beside the clamp.
    show_nodes : bool
        Mark ``result.curvature_nodes`` with red spheres on the centreline.
    clim : (float, float), optional
        Colour range of ``k_t``; fix it to compare pictures. By default the data range.

    Returns
    -------
    pathlib.Path
        ``path``, absolute.

    Raises
    ------
    ValueError
        On a bad argument, or a result whose positions or frames are not finite.
    RuntimeError
        When nothing can draw off screen (``choose_offscreen_backend``).
    """
    section = Section.parse(section)
    for name, value in (("width", width), ("thickness", thickness), ("radius", radius)):
        if not (np.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    window_size = tuple(int(v) for v in window_size)
    if len(window_size) != 2 or min(window_size) < 1:
        raise ValueError(f"window_size must be two positive integers, got {window_size!r}")
    path = check_picture_path(path)
    choose_offscreen_backend()
    import pyvista as pv

    pos = positions(result)
    if pos.shape[0] < 2:
        raise ValueError("a result needs at least two centreline points to be drawn")
    fields = node_fields(result)
    body, size = _body(pv, section, pos, fields, width, thickness, radius, _width_factor(result, fields["s"]))

    plotter = pv.Plotter(off_screen=True, window_size=list(window_size))
    try:
        plotter.set_background(BACKGROUND)
        plotter.add_mesh(body, scalars="k_t", cmap=CMAP, clim=_clim(fields["k_t"], clim), smooth_shading=True,
                         # Split at the ribbon's 90-degree edges so its faces stay flat-lit.
                         split_sharp_edges=section is Section.RIBBON, scalar_bar_args=SCALAR_BAR)
        # VTK puts a vertical bar's title right on its top label; lift it clear.
        plotter.scalar_bar.SetVerticalTitleSeparation(12)
        _add_clamp(pv, plotter, size)
        if show_nodes:
            _add_nodes(pv, plotter, result.curvature_nodes, fields["s"], pos, size)
        if show_flow:
            _add_flow(pv, plotter)
        if title:
            plotter.add_text(str(title), position="upper_left", font_size=12, color="black")
        if camera is None:
            plotter.camera_position = default_camera(plotter.bounds)
            # default_camera's distance assumes this view angle; pin it rather than trust a default.
            plotter.camera.view_angle = VIEW_ANGLE_DEG
        else:
            plotter.camera_position = camera
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.stem}.tmp{path.suffix.lower()}")  # PyVista reads the suffix in lower case
        try:
            plotter.screenshot(str(tmp))
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
    finally:
        plotter.close()
    return path


OPENGL_WINDOW = "VTK_DEFAULT_OPENGL_WINDOW"  # VTK's choice of render window class (VTK >= 9.4)
NO_BACKEND = ("cannot render off screen: there is no display (DISPLAY is unset), EGL cannot open one and OSMesa "
              "is not installed; install Mesa's EGL (libegl1) or OSMesa (libosmesa6), or run under a virtual "
              "display (xvfb-run dersim ...)")


def choose_offscreen_backend() -> str | None:
    """Pick VTK's off-screen render window where there is no display, before VTK makes one.

    On Linux without ``DISPLAY`` (or ``WAYLAND_DISPLAY``), VTK first tries X and prints a yellow
    "bad X server connection" warning before it falls back to EGL or OSMesa, and where neither works
    it crashes the process (a segmentation fault). So, unless ``VTK_DEFAULT_OPENGL_WINDOW`` is
    already set, this sets it to EGL when an EGL display can be initialised, else to OSMesa when
    its library loads, and raises ``RuntimeError`` (one line: what to install) when neither does.
    Elsewhere (a display, macOS, Windows) VTK's own choice stands. Returns the class set, or None.
    """
    if not sys.platform.startswith("linux") or os.environ.get(OPENGL_WINDOW):
        return None
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None
    if _egl_works():
        choice = "vtkEGLRenderWindow"
    elif _osmesa_loads():
        choice = "vtkOSOpenGLRenderWindow"
    else:
        raise RuntimeError(NO_BACKEND)
    os.environ[OPENGL_WINDOW] = choice
    return choice


def _egl_works() -> bool:
    """Whether EGL can open a display without a window system, as VTK's EGL window does: an EGL
    device (a GPU driver's, or Mesa's software one) through ``EGL_EXT_platform_device``, else the
    default display."""
    import ctypes

    try:
        egl = ctypes.CDLL("libEGL.so.1")
    except OSError:
        return False
    vp, ip = ctypes.c_void_p, ctypes.POINTER(ctypes.c_int)
    egl.eglGetProcAddress.restype, egl.eglGetProcAddress.argtypes = vp, [ctypes.c_char_p]
    egl.eglGetDisplay.restype, egl.eglGetDisplay.argtypes = vp, [vp]
    egl.eglInitialize.argtypes = [vp, ip, ip]
    egl.eglTerminate.argtypes = [vp]

    def opens(display) -> bool:
        major, minor = ctypes.c_int(), ctypes.c_int()
        if not display or not egl.eglInitialize(display, ctypes.byref(major), ctypes.byref(minor)):
            return False
        egl.eglTerminate(display)
        return True

    query = egl.eglGetProcAddress(b"eglQueryDevicesEXT")
    platform = egl.eglGetProcAddress(b"eglGetPlatformDisplayEXT")
    if query and platform:
        query = ctypes.CFUNCTYPE(ctypes.c_uint, ctypes.c_int, ctypes.POINTER(vp), ip)(query)
        platform = ctypes.CFUNCTYPE(vp, ctypes.c_uint, vp, vp)(platform)
        devices, count = (vp * 16)(), ctypes.c_int()
        if query(16, devices, ctypes.byref(count)):
            if any(opens(platform(EGL_PLATFORM_DEVICE, devices[k], None)) for k in range(count.value)):
                return True
    return opens(egl.eglGetDisplay(None))  # EGL_DEFAULT_DISPLAY


EGL_PLATFORM_DEVICE = 0x313F  # EGL_PLATFORM_DEVICE_EXT


def _osmesa_loads() -> bool:
    return library_loads(("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"))


SCALAR_BAR = {"title": "k_t", "color": "black", "vertical": True, "position_x": 0.88, "position_y": 0.15,
              "height": 0.7, "width": 0.06, "fmt": "%.3g"}


def _width_factor(result, s) -> np.ndarray:
    """The profile's width factor ``d(s)`` at the drawn stations (ones for a uniform rod)."""
    rod = getattr(result.scene, "rod", None)
    if rod is None or rod.profile is None:
        return np.ones(len(s))
    return rod.profile("d", np.asarray(s, dtype=float))


def _body(pv, section, pos, fields, width, thickness, radius, factor):
    """The rod's surface coloured by ``k_t``, its width or radius times ``factor`` (per station),
    and the size of its section."""
    k_t = fields["k_t"]
    if section is Section.RIBBON:
        frames = np.stack([fields["e_x"], fields["e_y"], fields["e_z"]], axis=1)
        body = ribbon_surface(pos, frames, width * factor, thickness)
        body.point_data["k_t"] = np.repeat(k_t, 4)
        return body, width * float(np.max(factor))
    line = pv.PolyData(pos, lines=np.concatenate([[len(pos)], np.arange(len(pos))]))
    line.point_data["k_t"] = k_t
    if np.all(factor == 1.0):
        return line.tube(radius=radius, n_sides=32, capping=True), 2.0 * radius
    line.point_data["radius"] = radius * factor
    tube = line.tube(scalars="radius", absolute=True, n_sides=32, capping=True)
    tube.set_active_scalars("k_t")
    return tube, 2.0 * radius * float(np.max(factor))


def _add_clamp(pv, plotter, size):
    """A plate under the root, a little wider than the section."""
    c = max(2.0 * size, 0.06)
    plotter.add_mesh(pv.Box(bounds=(-c, c, -c, c, -0.25 * c, 0.0)), color="dimgray", smooth_shading=False)


def _add_nodes(pv, plotter, curvature_nodes, s_nodes, pos, size):
    """Red spheres at the curvature nodes, on the centreline."""
    nodes = np.asarray(curvature_nodes, dtype=float).reshape(-1)
    nodes = nodes[np.isfinite(nodes)]
    if not nodes.size:
        return
    at = np.column_stack([np.interp(nodes, s_nodes, pos[:, k]) for k in range(3)])
    ball = pv.Sphere(radius=max(0.7 * size, 0.015))
    plotter.add_mesh(pv.PolyData(at).glyph(geom=ball, scale=False, orient=False), color=NODE_COLOR,
                     smooth_shading=True)


def _add_flow(pv, plotter):
    """An arrow along +X labelled U, upstream of the clamp and low, so it never hides the rod."""
    start = np.array([-0.45, 0.0, 0.08])
    plotter.add_mesh(pv.Arrow(start=start, direction=(1.0, 0.0, 0.0), scale=0.3), color="steelblue")
    plotter.add_point_labels([start + np.array([0.12, 0.0, 0.06])], ["U"], font_size=20, text_color="black",
                             show_points=False, shape=None, always_visible=True)
