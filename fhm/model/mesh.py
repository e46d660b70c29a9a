"""Head meshes from files: loading and cleaning (pymeshlab), and the mesh geometry fhm derives from them.

:func:`load_head` reads a triangle mesh - Wavefront ``.obj``, Stanford ``.ply`` (ASCII or binary) or
``.stl`` (ASCII or binary) - with pymeshlab, the design card's mesh library, and cleans it into a
:class:`~fhm.model.Head` every other part of fhm can rely on:

1. duplicate vertices are merged (an STL file is a triangle soup), duplicate faces, zero-area faces
   and unreferenced vertices are removed;
2. non-manifold edges (an edge shared by more than two faces) are repaired by removing faces and
   non-manifold vertices by splitting them;
3. faces are re-oriented coherently, holes are closed (a scan open at the neck gets a cap) and each
   connected component is turned outward: its signed volume ``sum(v0 . (v1 x v2)) / 6`` must be
   > 0, so faces are counter-clockwise seen from outside, as :class:`Head` documents;
4. what is left must be a closed two-manifold of positive volume, else the file is refused: the
   signed distance field (:mod:`fhm.generate.sdf`) needs an inside and an outside.

Repairs that change the surface (faces removed, holes closed) are reported as one
:class:`~fhm.errors.FhmWarning`; merging vertices and flipping orientation are silent. The cleaned
mesh keeps the file's vertex order where nothing was merged or removed (a vertex mask written for
the file's vertices then still applies; :func:`fhm.generate.mesh_scalp.load_scalp_mask`).

**Units and frame.** Coordinates are taken to be metres, like every fhm stage (``metersPerUnit =
1``), with Y up and the face towards +Z (the paper head's frame: the hairline rule of
:mod:`fhm.generate.scalp` depends on it). A head whose largest bounding-box side is outside
:data:`PLAUSIBLE_SIZE` (5-50 cm) loads with a warning that says to scale it; ``scale=`` multiplies
the coordinates on load (0.01 for a file in centimetres, 0.001 for millimetres).

**Normals** are not stored (a USD head carries none): :func:`vertex_normals` derives them from the
outward faces, the same for a head loaded from its source file or read back from a groom.

Bad input - a missing file, a directory, a file that is not a mesh of its extension, an empty mesh
or a point cloud, NaN or infinite coordinates, a mesh that stays open or non-manifold after repair,
counts above :data:`fhm.model.limits.MAX_HEAD_VERTICES` / :data:`~fhm.model.limits.MAX_HEAD_FACES`
or a file above :data:`~fhm.model.limits.MAX_HEAD_FILE_BYTES` - raises
:class:`~fhm.errors.FileFormatError`, :class:`~fhm.errors.ValidationError` or
:class:`~fhm.errors.LimitError` naming the file (and the attribute and index where known). Counts
are checked from the file's header (PLY, binary STL) before anything is allocated.
"""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path

import numpy as np

from ..errors import FhmWarning, FileFormatError, LimitError, ValidationError
from . import limits
from .head import Head

__all__ = ["load_head", "HEAD_SUFFIXES", "PLAUSIBLE_SIZE", "face_areas", "face_normals", "vertex_normals",
           "signed_volume", "bounding_ellipsoid"]

HEAD_SUFFIXES = (".obj", ".ply", ".stl")
"""File types :func:`load_head` reads."""

PLAUSIBLE_SIZE = (0.05, 0.5)
"""Range (m) of the largest bounding-box side of a plausible head; outside it :func:`load_head` warns."""


# -- geometry (NumPy, float64) ----------------------------------------------------------------------
def _arrays(head_or_vertices, faces=None) -> tuple[np.ndarray, np.ndarray]:
    if faces is None:
        return head_or_vertices.vertices.astype(np.float64), head_or_vertices.faces.astype(np.int64)
    return np.asarray(head_or_vertices, np.float64), np.asarray(faces, np.int64)


def face_normals(head_or_vertices, faces=None) -> np.ndarray:
    """(F, 3) float64 area vectors of the faces: ``(v1 - v0) x (v2 - v0) / 2`` (length = area, outward)."""
    v, f = _arrays(head_or_vertices, faces)
    return 0.5 * np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])


def face_areas(head_or_vertices, faces=None) -> np.ndarray:
    """(F,) float64 triangle areas."""
    return np.linalg.norm(face_normals(head_or_vertices, faces), axis=1)


def signed_volume(head_or_vertices, faces=None) -> float:
    """Volume enclosed by the faces, > 0 when they face outward: ``sum(v0 . (v1 x v2)) / 6``.

    Taken about the vertices' mean, so it does not lose precision far from the origin.

    >>> round(signed_volume(Head.ellipsoid((1.0, 1.0, 1.0), rings=64, segments=128)), 2)
    4.18
    """
    v, f = _arrays(head_or_vertices, faces)
    v = v - v.mean(axis=0)
    return float(np.einsum("ij,ij->", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])) / 6.0)


def vertex_normals(head_or_vertices, faces=None) -> np.ndarray:
    """(V, 3) float64 outward unit vertex normals: the faces' unit normals weighted by their corner angle.

    Angle weighting (Thürmer & Wüthrich 1998) does not depend on how the surface around a vertex is
    split into triangles. A vertex no face uses (or whose faces are all degenerate) gets +Y.
    """
    v, f = _arrays(head_or_vertices, faces)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    n = n / np.where(norm > 0, norm, 1.0)
    out = np.zeros_like(v)
    for c in range(3):
        a = v[f[:, (c + 1) % 3]] - v[f[:, c]]
        b = v[f[:, (c + 2) % 3]] - v[f[:, c]]
        angle = np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), (a * b).sum(axis=1))
        np.add.at(out, f[:, c], n * angle[:, None])
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return np.where(norm > 0, out / np.where(norm > 0, norm, 1.0), [0.0, 1.0, 0.0])


def bounding_ellipsoid(head_or_vertices) -> tuple[np.ndarray, np.ndarray]:
    """``(center, radii)`` (3,) float64 of the ellipsoid inscribed in the vertices' axis-aligned bounding box.

    For an analytic head (:meth:`Head.ellipsoid`) this is its own ellipsoid, up to the tessellation.
    fhm uses it as the frame of a mesh head: the direction ``(p - center) / radii`` of a point gives
    its azimuth and elevation for the hairline rule (:mod:`fhm.generate.mesh_scalp`).
    """
    v = getattr(head_or_vertices, "vertices", head_or_vertices)
    v = np.asarray(v, np.float64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    return 0.5 * (lo + hi), np.maximum(0.5 * (hi - lo), 1e-12)


# -- loading ------------------------------------------------------------------------------------------
def _fail(message: str, path, cls=FileFormatError, **where):
    raise cls(message, file=str(path), **where)


def _limit(count: int, cap: int, what: str, path) -> None:
    if count > cap:
        name = "MAX_HEAD_VERTICES" if what == "vertices" else "MAX_HEAD_FACES"
        _fail(f"declares {count:,} {what}, more than the limit of {cap:,} (fhm.model.limits.{name})", path,
              LimitError, attribute=what)


def _ply_header(path, data: bytes) -> tuple[dict, bool]:
    """Element counts of a PLY header and whether the body is ASCII."""
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        _fail("is not a PLY file (no 'ply ... end_header' header)", path)
    counts, ascii_ = {}, False
    for line in data[:end].decode("ascii", "replace").splitlines():
        words = line.split()
        if len(words) >= 2 and words[0] == "format":
            ascii_ = words[1] == "ascii"
        if len(words) == 3 and words[0] == "element":
            try:
                counts[words[1]] = int(words[2])
            except ValueError:
                _fail(f"PLY header line {line.strip()!r} has no element count", path)
    return counts, ascii_


_NONFINITE = re.compile(rb"(?i)(?<![a-z])(nan|inf)")


def _first_nonfinite_vertex(path, text_lines, prefix: bytes) -> None:
    """Raise naming the first vertex line (starting with ``prefix``) that holds NaN or inf."""
    index = 0
    for line in text_lines:
        s = line.lstrip()
        if s.startswith(prefix):
            if _NONFINITE.search(s):
                _fail(f"vertex {index} has a coordinate that is not finite (NaN or inf): {s.strip().decode(errors='replace')!r}",
                      path, ValidationError, attribute="vertices", index=index)
            index += 1


def _prescan(path: Path) -> int | None:
    """Check what can be checked before pymeshlab reads ``path``; returns the declared vertex count if known."""
    size = path.stat().st_size
    if size == 0:
        _fail("is empty", path)
    if size > limits.MAX_HEAD_FILE_BYTES:
        _fail(f"is {size:,} bytes, more than the limit of {limits.MAX_HEAD_FILE_BYTES:,} "
              "(fhm.model.limits.MAX_HEAD_FILE_BYTES)", path, LimitError)
    suffix = path.suffix.lower()
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    if suffix == ".ply":
        counts, ascii_ = _ply_header(path, head)
        _limit(counts.get("vertex", 0), limits.MAX_HEAD_VERTICES, "vertices", path)
        _limit(counts.get("face", 0), limits.MAX_HEAD_FACES, "faces", path)
        if ascii_:
            data = path.read_bytes()
            body = data[data.find(b"end_header"):].splitlines()[1:1 + counts.get("vertex", 0)]
            _first_nonfinite_vertex(path, body, b"")
        return counts.get("vertex")
    if suffix == ".stl":
        binary = not (head.lstrip().startswith(b"solid") and b"facet" in head)
        if binary:
            if size < 84:
                _fail(f"is not an STL file ({size} bytes, shorter than a binary STL header)", path)
            n = int.from_bytes(head[80:84], "little")
            _limit(n, limits.MAX_HEAD_FACES, "faces", path)
            if size < 84 + 50 * n:
                _fail(f"is a truncated binary STL: its header declares {n:,} triangles ({84 + 50 * n:,} bytes), "
                      f"the file has {size:,} bytes", path)
            tri = np.frombuffer(path.read_bytes(), np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
                                count=n, offset=84)
            bad = ~np.isfinite(tri["v"]).all(axis=(1, 2))
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                _fail(f"triangle {i} has a vertex coordinate that is not finite (NaN or inf)", path, ValidationError,
                      attribute="vertices", index=i)
        else:
            _first_nonfinite_vertex(path, path.read_bytes().splitlines(), b"vertex")
        return None
    # .obj
    lines = path.read_bytes().splitlines()
    if not any(line.lstrip().startswith(b"v ") for line in lines):
        _fail("is not a Wavefront OBJ mesh (no 'v x y z' vertex lines)", path)
    _first_nonfinite_vertex(path, lines, b"v ")
    n = sum(1 for line in lines if line.lstrip().startswith(b"v "))
    _limit(n, limits.MAX_HEAD_VERTICES, "vertices", path)
    return n


def _meshlab_message(exc: Exception) -> str:
    """pymeshlab's multi-line error as one line (its 'Error details' when it gives them)."""
    text = str(exc).strip()
    m = re.search(r"Error details:\s*(.+)", text)
    detail = m.group(1) if m else text.splitlines()[-1] if text else type(exc).__name__
    return re.sub(r"\s+", " ", detail).strip()


def _components(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Connected component of each face (faces sharing a vertex are connected)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = len(faces)
    rows = np.repeat(np.arange(f), 3)
    graph = coo_matrix((np.ones(3 * f), (rows, faces.reshape(-1))), shape=(f, n_vertices)).tocsr()
    _, vlabel = connected_components(graph.T @ graph, directed=False)
    return vlabel[faces[:, 0]]


def load_head(path, *, scale: float = 1.0) -> Head:
    """A cleaned, closed, outward-oriented :class:`Head` from a ``.obj``, ``.ply`` or ``.stl`` mesh file.

    See the module notes for the cleaning steps, the units (metres) and the errors.

    Parameters
    ----------
    path : str or path-like
        The mesh file; the extension chooses the format.
    scale : float
        Multiplies every coordinate (> 0): 0.01 for a file in centimetres.

    Returns
    -------
    Head
        Triangles counter-clockwise seen from outside, no analytic ellipsoid.
    """
    path = Path(os.fspath(path))
    if not (isinstance(scale, (int, float, np.floating, np.integer)) and not isinstance(scale, bool)
            and np.isfinite(scale) and scale > 0):
        raise ValidationError(f"must be a finite number > 0, got {scale!r}", attribute="scale")
    suffix = path.suffix.lower()
    if suffix not in HEAD_SUFFIXES:
        _fail(f"is not a head mesh fhm reads (extension {suffix or 'none'}; expected {', '.join(HEAD_SUFFIXES)})", path)
    if not path.exists():
        _fail("no such file", path)
    if not path.is_file():
        _fail("is not a regular file", path)
    if not os.access(path, os.R_OK):
        _fail("cannot be read (permission denied)", path)
    declared = _prescan(path)

    import pymeshlab

    ms = pymeshlab.MeshSet()
    try:
        ms.load_new_mesh(str(path))
    except Exception as exc:  # pymeshlab raises PyMeshLabException (or bad_alloc) for unreadable files
        _fail(f"cannot be read as a {suffix[1:].upper()} mesh: {_meshlab_message(exc)}", path)
    mesh = ms.current_mesh()
    nv, nf = mesh.vertex_number(), mesh.face_number()
    if nv == 0:
        _fail("holds no vertices", path)
    if nf == 0:
        _fail(f"holds no triangles ({nv:,} vertices, a point cloud?): a head must be a triangle mesh", path,
              attribute="faces")
    if declared is not None and nv < declared:
        _fail(f"declares {declared:,} vertices but only {nv:,} could be read (NaN, inf or malformed coordinates)",
              path, ValidationError, attribute="vertices")
    _limit(nv, limits.MAX_HEAD_VERTICES, "vertices", path)
    _limit(nf, limits.MAX_HEAD_FACES, "faces", path)
    changed = []
    try:
        ms.meshing_remove_duplicate_vertices()
        ms.meshing_remove_duplicate_faces()
        ms.meshing_remove_null_faces()
        ms.meshing_remove_unreferenced_vertices()
        before = ms.current_mesh().face_number()
        ms.meshing_repair_non_manifold_edges(method="Remove Faces")
        ms.meshing_repair_non_manifold_vertices()
        ms.meshing_remove_unreferenced_vertices()
        removed = before - ms.current_mesh().face_number()
        if removed:
            changed.append(f"removed {removed:,} faces at non-manifold edges")
        if ms.current_mesh().face_number() == 0:
            _fail("has no faces left after removing duplicate, zero-area and non-manifold ones", path,
                  attribute="faces")
        ms.meshing_re_orient_faces_coherently()
        topo = ms.get_topological_measures()
        if topo["boundary_edges"] > 0:
            holes = int(topo["number_holes"])
            ms.meshing_close_holes(maxholesize=int(topo["boundary_edges"]) + 1, newfaceselected=False)
            ms.meshing_re_orient_faces_coherently()
            topo = ms.get_topological_measures()
            changed.append(f"closed {holes} hole{'s' if holes != 1 else ''}")
    except FileFormatError:
        raise
    except Exception as exc:
        _fail(f"cannot be cleaned: {_meshlab_message(exc)}", path)
    if topo["boundary_edges"] > 0:
        _fail(f"is not closed: {topo['boundary_edges']:,} boundary edges remain after closing holes (fhm needs an "
              "inside and an outside; close the mesh in a modeller)", path, attribute="faces")
    if not topo["is_mesh_two_manifold"]:
        _fail(f"is not a two-manifold after repair ({topo['non_two_manifold_edges']:,} non-manifold edges, "
              f"{topo['non_two_manifold_vertices']:,} non-manifold vertices)", path, attribute="faces")
    mesh = ms.current_mesh()
    v = mesh.vertex_matrix().astype(np.float64) * float(scale)
    f = mesh.face_matrix().astype(np.int64)
    if not np.isfinite(v).all():
        i = int(np.flatnonzero(~np.isfinite(v).all(axis=1))[0])
        _fail("vertex coordinate is not finite (NaN or inf)", path, ValidationError, attribute="vertices", index=i)
    # each component outward: positive signed volume
    label = _components(f, len(v))
    centered = v - v.mean(axis=0)
    vol6 = np.einsum("ij,ij->i", centered[f[:, 0]], np.cross(centered[f[:, 1]], centered[f[:, 2]]))
    comp_vol = np.bincount(label, weights=vol6)
    flip = comp_vol[label] < 0
    if flip.any():
        f[flip] = f[flip][:, ::-1]
    volume = float(np.abs(comp_vol).sum() / 6.0)
    extent = v.max(axis=0) - v.min(axis=0)
    if not volume > 1e-9 * float(extent.max()) ** 3:
        _fail("encloses no volume (a flat or degenerate surface): a head must be a closed solid", path,
              attribute="faces")
    if changed:
        warnings.warn(f"{path}: repaired the mesh: {', '.join(changed)}", FhmWarning, stacklevel=2)
    size = float(extent.max())
    lo, hi = PLAUSIBLE_SIZE
    if not lo <= size <= hi:
        warnings.warn(f"{path}: the head is {size:.4g} m across; fhm assumes metres and expects a head of "
                      f"{lo * 100:g}-{hi * 100:g} cm: scale it (scale=0.01 for centimetres, 0.001 for millimetres)",
                      FhmWarning, stacklevel=2)
    try:
        return Head(v, f.astype(np.int32))
    except ValidationError as exc:
        raise exc.located(file=str(path)) from None
