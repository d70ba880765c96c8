"""Rendering and VTK export of a hand-built Result (no solver involved)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from dersim.export import node_fields, node_frames, result_to_polydata, write_pvd, write_vtk
from dersim.results import Result, Status, curvature_nodes

pv = pytest.importorskip("pyvista")
meshio = pytest.importorskip("meshio")

KAPPA0 = 1.2
TWIST = 2.0 * np.pi  # total twist over the length, radians


def _kappa(s):
    # Curvature varying along s (peaks at s = 0 and 0.5) so the colouring has something to show.
    return KAPPA0 * (1.0 + 0.5 * np.cos(4.0 * np.pi * s))


def _theta(s):
    """Tangent angle from +Z towards +X: the integral of ``_kappa``."""
    return KAPPA0 * (s + 0.5 * np.sin(4.0 * np.pi * s) / (4.0 * np.pi))


def _centreline(s):
    """``r(s)`` of the planar curve in the X-Z plane, by fine trapezoidal quadrature."""
    fine = np.linspace(0.0, 1.0, 20001)
    th = _theta(fine)
    t = np.column_stack([np.sin(th), np.zeros_like(th), np.cos(th)])
    steps = 0.5 * (t[1:] + t[:-1]) * np.diff(fine)[:, None]
    r = np.concatenate([np.zeros((1, 3)), np.cumsum(steps, axis=0)])
    return np.column_stack([np.interp(s, fine, r[:, k]) for k in range(3)])


def _frames(s):
    """Material frames (rows e_x, e_y, e_z): the curve's Frenet-like frame twisted by ``TWIST s``.

    Unturned, ``a1 = (cos th, 0, -sin th)``, ``a2 = e_Y``, ``t = (sin th, 0, cos th)``; then
    ``e_x``, ``e_y`` turn about ``t`` by ``phi = TWIST s`` (right-handed, docs/physics.md, "Frames").
    """
    th, phi = _theta(s), TWIST * s
    a1 = np.column_stack([np.cos(th), np.zeros_like(th), -np.sin(th)])
    a2 = np.tile([0.0, 1.0, 0.0], (len(s), 1))
    t = np.column_stack([np.sin(th), np.zeros_like(th), np.cos(th)])
    ex = np.cos(phi)[:, None] * a1 + np.sin(phi)[:, None] * a2
    ey = -np.sin(phi)[:, None] * a1 + np.cos(phi)[:, None] * a2
    return np.stack([ex, ey, t], axis=1)


def make_result(n: int = 60, layout: str = "dr") -> Result:
    """A twisted, bent rod in the DR layout (frames at edge midpoints) or the BVP one (same s)."""
    s_nodes = np.linspace(0.0, 1.0, n + 1)
    s_frames = 0.5 * (s_nodes[1:] + s_nodes[:-1]) if layout == "dr" else s_nodes.copy()
    s = s_nodes.copy()
    frames = _frames(s_frames)
    # Darboux vector kappa a2 + phi' t, in the material frame.
    phi = TWIST * s
    kx, ky = _kappa(s) * np.sin(phi), _kappa(s) * np.cos(phi)
    kappa_t = np.hypot(kx, ky)
    positions = _centreline(s_nodes)
    psi = np.arctan2(-frames[:, 1, 0], frames[:, 0, 0])
    return Result(
        method=layout, status=Status.CONVERGED, reason="synthetic", iterations=0, residual=0.0, floor=0.0,
        tol=1e-8, wall_time_s=0.0, n=n, s_nodes=s_nodes, positions=positions, s_frames=s_frames,
        frames=frames, s=s, kx=kx, ky=ky, twist=np.full_like(s, TWIST), kappa_t=kappa_t, psi=psi,
        root_force=np.zeros(3), root_moment=np.zeros(3), root_bending_moment=0.0, drag=0.0,
        tip=positions[-1].copy(), curvature_nodes=curvature_nodes(s, kappa_t), max_strain=0.0,
    )


@pytest.fixture(scope="module")
def result():
    return make_result()


def test_synthetic_result_is_what_it_claims(result):
    # The hand-built fixture itself: nodes at 0 and 0.5, frames orthonormal, e_z along r'.
    np.testing.assert_allclose(result.curvature_nodes, [0.0, 0.5, 1.0])  # both ends hold curvature here
    f = result.frames
    eye = np.broadcast_to(np.eye(3), f.shape)
    np.testing.assert_allclose(np.einsum("qij,qkj->qik", f, f), eye, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(f), 1.0, atol=1e-12)
    chords = np.diff(result.positions, axis=0)
    chords /= np.linalg.norm(chords, axis=1)[:, None]
    assert np.min(np.einsum("qj,qj->q", chords, f[:, 2])) > 1.0 - 1e-3


def test_node_frames_layouts(result):
    # DR layout: slerped frames at the nodes are rotations and close to the analytic ones
    # (O(h^2) inside, O(h) at the two end nodes which take the nearest edge's frame).
    got = node_frames(result)
    assert got.shape == (len(result.s_nodes), 3, 3)
    eye = np.broadcast_to(np.eye(3), got.shape)
    np.testing.assert_allclose(np.einsum("pij,pkj->pik", got, got), eye, atol=1e-12)
    exact = _frames(result.s_nodes)
    h = 1.0 / result.n
    assert np.max(np.abs(got[1:-1] - exact[1:-1])) < 2.0 * (TWIST * h) ** 2
    assert np.max(np.abs(got[[0, -1]] - exact[[0, -1]])) < 2.0 * TWIST * h
    # BVP layout: frames already at the nodes come back unchanged.
    bvp = make_result(layout="bvp")
    np.testing.assert_allclose(node_frames(bvp), bvp.frames, atol=1e-12)


def test_psi_is_unwrapped_before_interpolation(result):
    # psi crosses +-pi on a 2 pi twist; a naive interp would put a node near 0 at the jump.
    fields = node_fields(result)
    exact = np.arctan2(-_frames(result.s_nodes)[:, 1, 0], _frames(result.s_nodes)[:, 0, 0])
    diff = np.abs(np.angle(np.exp(1j * (fields["psi"] - exact))))
    # Inside, psi is linear in s here, so interpolation is exact; the two end nodes take the
    # nearest edge's value, off by TWIST h / 2. (Interpolating the wrapped angle errs by ~pi.)
    assert np.max(diff[1:-1]) < 1e-10
    assert np.max(diff[[0, -1]]) <= 0.5 * TWIST / result.n + 1e-12
    assert np.all(np.abs(fields["psi"]) <= np.pi)
    assert np.all(np.diff(fields["psi_unwrapped"]) > 0.0)


def _read_png(path):
    # pyvista reads PNGs through VTK's reader, so the test needs no imaging package.
    img = pv.read(str(path))
    w, h, _ = img.dimensions
    rgb = np.asarray(img.point_data.active_scalars)[:, :3]
    return w, h, rgb


@pytest.mark.parametrize("section", ["ribbon", "circular"])
def test_render_writes_a_real_picture(tmp_path, result, section):
    size = (640, 480)
    out = tmp_path / "pics" / f"{section}.png"
    from dersim.render import render_result

    got = render_result(
        result, out, section=section, window_size=size, title=section, clim=(0.0, 2.0)
    )
    assert got == out and out.is_file()
    w, h, rgb = _read_png(out)
    assert (w, h) == size
    # Shading plus a colour map gives hundreds of colours; a blank or flat image has a handful.
    colours = np.unique(rgb, axis=0)
    assert len(colours) > 100
    # Measured at 640x480: clamp, arrow, label, title and scalar bar alone (the rod drawn
    # invisibly thin) cover ~2.5% of the pixels; with the rod (and nodes) ~6.5-7%. 4% sits
    # between, so the check fails if the rod itself is missing.
    non_background = np.any(rgb != 255, axis=1).mean()
    assert non_background > 0.04
    # The k_t colours really are on the body: with clim (0, 2) and k_t in [0.6, 1.8] the rod shows
    # viridis' green-teal that nothing else in the scene has (scalar bar cropped off on the
    # right). Measured ~0.9% (ribbon) and ~1.4% (tube) of the cropped picture; 0 without the rod.
    img = rgb.reshape(h, w, 3)[:, : int(0.85 * w)].astype(int)
    greenish = (img[..., 1] > img[..., 0] + 40) & (img[..., 1] > img[..., 2] - 20)
    assert greenish.mean() > 0.003


def test_render_rejects_bad_input(tmp_path, result):
    from dersim.render import render_result

    bad = make_result()
    bad.positions[5, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        render_result(bad, tmp_path / "x.png")
    with pytest.raises(ValueError, match="section"):
        render_result(result, tmp_path / "x.png", section="square")
    with pytest.raises(ValueError, match="width"):
        render_result(result, tmp_path / "x.png", width=0.0)
    # VTK refused .txt after the picture was drawn, and a path without a suffix got .png added
    # while the caller was told the path it gave.
    for name in ("x.txt", "x"):
        with pytest.raises(ValueError, match=r"path must end in \.png \(or \.jpg"):
            render_result(result, tmp_path / name)
    assert list(tmp_path.iterdir()) == []


def test_render_format_follows_the_suffix_and_the_write_is_whole(tmp_path, result, monkeypatch):
    from dersim.render import render_result

    size = (320, 240)
    got = render_result(result, tmp_path / "x.JPG", window_size=size)  # any case: VTK's own check is lower case
    assert got == tmp_path / "x.JPG" and got.read_bytes()[:3] == b"\xff\xd8\xff"  # JPEG's start of image
    monkeypatch.setenv("HOME", str(tmp_path))  # "~/x.png" is where PyVista would put it, moved there whole
    png = render_result(result, "~/x.png", window_size=size)
    assert png == tmp_path / "x.png" and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    before = png.read_bytes()
    import pyvista

    def torn(self, filename, *args, **kwargs):  # a render stopped while its file is half written
        with open(filename, "wb") as fh:
            fh.write(b"\x89PN")
        raise KeyboardInterrupt

    monkeypatch.setattr(pyvista.Plotter, "screenshot", torn)
    with pytest.raises(KeyboardInterrupt):
        render_result(result, png, window_size=size)
    assert png.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.JPG", "x.png"]


def test_polydata_fields(result):
    poly = result_to_polydata(result)
    assert poly.n_points == len(result.s_nodes)
    assert poly.n_lines == 1
    for key in ("s", "k_t", "kx", "ky", "twist", "psi", "e_x", "e_y"):
        assert key in poly.point_data
    np.testing.assert_allclose(poly.point_data["e_y"], node_frames(result)[:, 1], atol=0)


@pytest.mark.parametrize("suffix", [".vtu", ".vtk"])
def test_write_vtk_reads_back_with_meshio(tmp_path, result, suffix):
    path = write_vtk(result, tmp_path / "sub" / f"rod{suffix}")
    assert path.is_file()
    # Only the final file remains: the temporary one was renamed, not left beside it.
    assert [p.name for p in path.parent.iterdir()] == [path.name]
    mesh = meshio.read(path)
    p = len(result.s_nodes)
    np.testing.assert_allclose(mesh.points, result.positions, atol=1e-12)
    for key in ("s", "k_t", "kx", "ky", "twist", "psi"):
        assert mesh.point_data[key].shape == (p,), key
    # Here s == s_nodes, so the node values are the inputs themselves.
    np.testing.assert_allclose(mesh.point_data["k_t"], result.kappa_t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mesh.point_data["kx"], result.kx, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mesh.point_data["s"], result.s_nodes, rtol=0, atol=1e-12)
    assert mesh.point_data["e_x"].shape == (p, 3)
    assert sum(len(c.data) for c in mesh.cells) == p - 1


def test_write_vtk_vtp_and_overwrite(tmp_path, result):
    path = tmp_path / "rod.vtp"
    write_vtk(result, path)
    write_vtk(make_result(n=30), path)  # replacing an existing file
    poly = pv.read(path)
    assert poly.n_points == 31
    np.testing.assert_allclose(poly.point_data["k_t"], make_result(n=30).kappa_t, atol=1e-12)
    with pytest.raises(ValueError, match="must end"):
        write_vtk(result, tmp_path / "rod.txt")


def test_write_pvd(tmp_path):
    results = [make_result(n=n) for n in (20, 30, 40)]
    times = [0.5, 1.0, 1.5]
    pvd = write_pvd(results, tmp_path / "sweep.pvd", times=times)
    root = ET.parse(pvd).getroot()
    assert root.get("type") == "Collection"
    sets = root.findall("./Collection/DataSet")
    assert [float(d.get("timestep")) for d in sets] == times
    for d, r in zip(sets, results):
        piece = tmp_path / d.get("file")
        assert piece.is_file() and piece.parent == tmp_path / "sweep"
        mesh = meshio.read(piece)
        np.testing.assert_allclose(mesh.point_data["k_t"], r.kappa_t, atol=1e-12)
    # ParaView's own reader path (through pyvista) opens the collection too.
    reader = pv.get_reader(str(pvd))
    assert len(reader.time_values) == 3
    with pytest.raises(ValueError, match="times"):
        write_pvd(results, tmp_path / "bad.pvd", times=[0.0])


def test_write_vtk_is_atomic(tmp_path, result, monkeypatch):
    # A writer that dies half-way must leave the previous file intact and no temporary behind.
    path = write_vtk(make_result(n=30), tmp_path / "rod.vtu")
    before = path.read_bytes()

    def torn_write(filename, *args, **kwargs):
        with open(filename, "wb") as fh:
            fh.write(b"<VTKFile trunc")
        raise KeyboardInterrupt

    monkeypatch.setattr(meshio, "write", torn_write)
    with pytest.raises(KeyboardInterrupt):
        write_vtk(result, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["rod.vtu"]
