"""Export a :class:`~dersim.results.Result` for ParaView and other VTK readers.

These are thin functions over the result's numpy arrays. The core package never imports this
module, and pyvista/meshio are imported inside the functions that need them, so
``import dersim`` stays free of the visualisation stack.

Fields live at different arclengths in a result (docs/physics.md, "The discrete rod" and
:mod:`dersim.results`): positions at ``s_nodes``, frames and ``psi`` at ``s_frames``, curvatures
at ``s``. Everything written here is brought to the nodes, the points of the polyline.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

__all__ = ["node_frames", "node_fields", "positions", "result_to_polydata", "write_vtk", "write_pvd",
           "write_branch_series"]

# meshio can read these back; ".vtp" is written through pyvista (meshio has no .vtp reader).
_MESHIO_FORMATS = {".vtu": "vtu", ".vtk": "vtk"}
_SUFFIXES = (".vtu", ".vtk", ".vtp")


def _increasing(name: str, s: np.ndarray) -> np.ndarray:
    s = np.asarray(s, dtype=float).reshape(-1)
    if s.size == 0 or not np.all(np.isfinite(s)):
        raise ValueError(f"{name} must be a non-empty array of finite arclengths")
    if s.size > 1 and not np.all(np.diff(s) > 0.0):
        raise ValueError(f"{name} must be strictly increasing")
    return s


def node_frames(result) -> np.ndarray:
    """Material frames interpolated to the node arclengths ``result.s_nodes``.

    The frames are interpolated as rotations (spherical linear interpolation between the two
    frames that bracket each node), so every returned frame is orthonormal and right-handed. Nodes
    outside ``[s_frames[0], s_frames[-1]]`` (the two end nodes of the discrete rod, whose frames
    live at edge midpoints) take the nearest frame. When ``s_frames`` equals ``s_nodes`` (the BVP
    layout) the frames come back unchanged up to rounding.

    Parameters
    ----------
    result : Result

    Returns
    -------
    numpy.ndarray, shape (P, 3, 3)
        ``out[i]`` has rows ``e_x, e_y, e_z`` at ``s_nodes[i]``.

    Raises
    ------
    ValueError
        If the frames are not finite or the arclengths are not strictly increasing.
    """
    from scipy.spatial.transform import Rotation, Slerp

    s_nodes = _increasing("s_nodes", result.s_nodes)
    s_frames = _increasing("s_frames", result.s_frames)
    frames = np.asarray(result.frames, dtype=float)
    if frames.shape != (s_frames.size, 3, 3):
        raise ValueError(f"frames must have shape ({s_frames.size}, 3, 3), got {frames.shape}")
    if not np.all(np.isfinite(frames)):
        raise ValueError("frames hold non-finite values; cannot interpolate them")
    # Rotation wants matrices whose columns are the material axes; ours are rows.
    rots = Rotation.from_matrix(np.transpose(frames, (0, 2, 1)))
    if s_frames.size == 1:
        out = np.repeat(rots.as_matrix()[None, 0], s_nodes.size, axis=0)
    else:
        out = Slerp(s_frames, rots)(np.clip(s_nodes, s_frames[0], s_frames[-1])).as_matrix()
    return np.transpose(out, (0, 2, 1))


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles brought back into ``(-pi, pi]``, the range of ``atan2`` that ``Result.psi`` uses."""
    return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)


def node_fields(result) -> dict[str, np.ndarray]:
    """The result's fields at the node arclengths, as a dict of numpy arrays.

    Scalars are linearly interpolated (``numpy.interp``, constant beyond the ends). ``psi`` is
    unwrapped before interpolation, since it is an ``atan2`` angle and a twisted rod wraps it
    through ``+-pi``; it is returned wrapped again (``psi``) and unwrapped (``psi_unwrapped``).

    Parameters
    ----------
    result : Result

    Returns
    -------
    dict
        ``s`` (the node arclengths), ``k_t``, ``kx``, ``ky``, ``twist``, ``psi``,
        ``psi_unwrapped``, each of shape (P,), and ``e_x``, ``e_y``, ``e_z`` of shape (P, 3).
    """
    s_nodes = _increasing("s_nodes", result.s_nodes)
    s = _increasing("s", result.s)
    s_frames = _increasing("s_frames", result.s_frames)
    out = {"s": s_nodes.copy()}
    for key, name in (("k_t", "kappa_t"), ("kx", "kx"), ("ky", "ky"), ("twist", "twist")):
        values = np.asarray(getattr(result, name), dtype=float).reshape(-1)
        if values.size != s.size:
            raise ValueError(f"{name} has {values.size} values but s has {s.size}")
        out[key] = np.interp(s_nodes, s, values)
    psi = np.asarray(result.psi, dtype=float).reshape(-1)
    if psi.size != s_frames.size:
        raise ValueError(f"psi has {psi.size} values but s_frames has {s_frames.size}")
    psi_unwrapped = np.interp(s_nodes, s_frames, np.unwrap(psi))
    out["psi"] = _wrap(psi_unwrapped)
    out["psi_unwrapped"] = psi_unwrapped
    frames = node_frames(result)
    out["e_x"], out["e_y"], out["e_z"] = frames[:, 0], frames[:, 1], frames[:, 2]
    return out


def positions(result) -> np.ndarray:
    pos = np.asarray(result.positions, dtype=float)
    n_nodes = np.asarray(result.s_nodes).size
    if pos.shape != (n_nodes, 3):
        raise ValueError(f"positions must have shape ({n_nodes}, 3), got {pos.shape}")
    if not np.all(np.isfinite(pos)):
        raise ValueError("positions hold non-finite values (a diverged solve?)")
    return pos


def result_to_polydata(result):
    """The centreline as a ``pyvista.PolyData`` polyline with the fields of :func:`node_fields`.

    Parameters
    ----------
    result : Result

    Returns
    -------
    pyvista.PolyData
        One polyline through ``result.positions``; point data ``s``, ``k_t``, ``kx``, ``ky``,
        ``twist``, ``psi``, ``psi_unwrapped`` and the vectors ``e_x``, ``e_y``, ``e_z``; field
        data ``method`` and ``converged`` so a file says what produced it.
    """
    import pyvista as pv

    pos = positions(result)
    fields = node_fields(result)
    n = pos.shape[0]
    poly = pv.PolyData(pos, lines=np.concatenate([[n], np.arange(n)]))
    for key, values in fields.items():
        poly.point_data[key] = values
    poly.field_data["method"] = np.array([str(result.method)])
    poly.field_data["converged"] = np.array([int(bool(result.converged))])
    return poly


def _atomic_target(path: Path):
    """A temporary file beside ``path``, so ``os.replace`` onto it stays on one filesystem."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    return Path(tmp)


def _commit(tmp: Path, path: Path) -> None:
    # mkstemp makes the file private (0600); give it the mode the old file had, or a readable one.
    try:
        mode = path.stat().st_mode & 0o7777
    except FileNotFoundError:
        mode = 0o644
    os.chmod(tmp, mode)
    # fsync before the rename: otherwise a crash can leave the new name on an empty file.
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def write_vtk(result, path) -> Path:
    """Write the centreline and its node fields to a VTK file, atomically.

    The format follows the suffix: ``.vtu`` (XML unstructured grid of line cells, through
    meshio) and ``.vtk`` (legacy, through meshio) read back with ``meshio.read``; ``.vtp`` (XML
    polydata, through pyvista) reads back with pyvista or ParaView but not meshio, which has no
    ``.vtp`` reader. The file is written to a temporary name in the same folder and renamed over
    ``path``, so an interrupted run leaves either the old file or the new one, never a torn one.

    Parameters
    ----------
    result : Result
    path : str or os.PathLike
        Ends in ``.vtu``, ``.vtk`` or ``.vtp``. Parent folders are created.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in _SUFFIXES:
        raise ValueError(f"path must end in one of {_SUFFIXES}, got {str(path)!r}")
    poly = result_to_polydata(result)
    tmp = _atomic_target(path)
    try:
        if suffix == ".vtp":
            from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

            # pyvista's save() insists on the suffix, and the temp name has none; use VTK directly.
            writer = vtkXMLPolyDataWriter()
            writer.SetFileName(str(tmp))
            writer.SetInputData(poly)
            writer.SetDataModeToBinary()
            if writer.Write() != 1:
                raise OSError(f"VTK could not write {tmp}")
        else:
            import meshio

            n = poly.n_points
            cells = [("line", np.column_stack([np.arange(n - 1), np.arange(1, n)]))]
            point_data = {k: np.asarray(poly.point_data[k]) for k in poly.point_data.keys()}
            mesh = meshio.Mesh(np.asarray(poly.points, dtype=float), cells, point_data=point_data)
            meshio.write(str(tmp), mesh, file_format=_MESHIO_FORMATS[suffix])
        _commit(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_pvd(results, path, *, times=None, name: str = "step", ext: str = ".vtu") -> Path:
    """Write a ParaView collection (``.pvd``) of results, one VTK file per result.

    The pieces go to a folder beside the collection named after it (``sweep.pvd`` ->
    ``sweep/step_0000.vtu`` ...), and the collection refers to them by relative path so the pair
    can be moved together. Each piece and then the collection are written atomically; the
    collection is written last, so it never refers to a piece that is not yet on disk. Pieces
    left in the folder by an earlier, longer run are not deleted, only no longer referenced.

    Parameters
    ----------
    results : sequence of Result
        A sweep or a continuation path, in order.
    path : str or os.PathLike
        The ``.pvd`` file.
    times : sequence of float, optional
        The ``timestep`` of each piece (the swept parameter, say); ``0, 1, 2, ...`` by default.
    name : str
        Prefix of the piece file names.
    ext : {".vtu", ".vtk", ".vtp"}
        Format of the pieces; the default ``.vtu`` also reads back with meshio.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    path = Path(path)
    if path.suffix.lower() != ".pvd":
        raise ValueError(f"path must end in .pvd, got {str(path)!r}")
    ext = ext if ext.startswith(".") else "." + ext
    if ext.lower() not in _SUFFIXES:
        raise ValueError(f"ext must be one of {_SUFFIXES}, got {ext!r}")
    if not name or os.sep in name or (os.altsep and os.altsep in name):
        raise ValueError(f"name must be a plain file-name prefix, got {name!r}")
    results = list(results)
    if times is None:
        times = np.arange(len(results), dtype=float)
    times = np.asarray(times, dtype=float).reshape(-1)
    if times.size != len(results):
        raise ValueError(f"times has {times.size} values for {len(results)} results")
    if not np.all(np.isfinite(times)):
        raise ValueError("times must be finite")

    folder = path.with_suffix("")
    digits = max(4, len(str(max(len(results) - 1, 0))))
    entries = []
    for i, (result, t) in enumerate(zip(results, times)):
        piece = folder / f"{name}_{i:0{digits}d}{ext}"
        write_vtk(result, piece)
        rel = piece.relative_to(path.parent).as_posix()
        entries.append(
            f'    <DataSet timestep="{float(t)!r}" group="" part="0" file={quoteattr(rel)}/>'
        )
    xml = "\n".join(
        [
            '<?xml version="1.0"?>',
            '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
            "  <Collection>",
            *entries,
            "  </Collection>",
            "</VTKFile>",
            "",
        ]
    )
    tmp = _atomic_target(path)
    try:
        tmp.write_text(xml, encoding="utf-8")
        _commit(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_branch_series(branches, directory) -> Path:
    """The states along ``branches`` as VTK files and a ParaView series (``branch.pvd``) in
    ``directory``; the series' time is the point's place along the branches (the parameter can turn
    back at a fold; it is in the CSV)."""
    from dersim.branch.params import with_param
    from dersim.measure import measure
    from dersim.results import Status
    from dersim.rod.model import RodModel

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    results = []
    for b in branches:  # a branch's points are one batch: one model, one measuring launch
        k = len(b.points)
        if not k:
            continue
        model = RodModel.build([with_param(b.scene, b.param, p.value) for p in b.points], b.n)
        results += measure(model, np.stack([p.state for p in b.points]), method="dr", status=[Status.CONVERGED] * k,
                           reason=[""] * k, iterations=[0] * k, tol=1e-9)
    return write_pvd(results, directory / "branch.pvd", times=np.arange(len(results)), name="point")
