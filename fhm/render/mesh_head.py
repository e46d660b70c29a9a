"""Mesh heads in the renderer: a z-buffered rasterizer of a :class:`~fhm.model.Head`'s triangles.

The ellipsoid head is ray-cast analytically (:func:`fhm.render._kernels.head_ellipsoid`); a head
that is only a mesh (:func:`fhm.model.load_head`) is drawn here, with the same outputs and the same
conventions, so that the hair compositor can take either:

- ``samples`` x ``samples`` stratified samples per pixel, at ``(j + (sj + 0.5) / samples,
  i + (si + 0.5) / samples)`` for pixel column j, row i (the ellipsoid's rays), box-filtered;
- **depth** is the camera depth (distance along ``camera.forward``, the ``z`` of
  :func:`~fhm.render._kernels.project_points`) of the nearest surface over the pixel's samples that
  hit, inf where none does; **cover** is the fraction of the samples that hit;
- **colour** is premultiplied RGBA: the mean of the hit samples' shaded colours (misses count 0),
  plus ``(1 - cover) x background`` with alpha 1 over an opaque background, or alpha = cover when
  ``background`` is None (transparent).

Rasterization: the vertices are projected once (float64); every triangle gets its pixel bounding
box and is binned into :data:`RASTER_TILE`-pixel screen tiles in triangle order; one ``prange``
iteration per tile then tests every sample of the triangle's box inside the tile against its three
edge functions and keeps the nearest one per sample in a per-thread z-buffer (no two threads ever
write one pixel). A sample is inside when its three edge functions share a sign (triangles of
either winding) or are zero. Triangles facing away from the camera are skipped when the mesh is
closed, coherently oriented and outward (what :func:`~fhm.model.load_head` and
:meth:`Head.ellipsoid <fhm.model.Head.ellipsoid>` make; checked once per head): the front faces
then hide them everywhere. Any other mesh draws both sides. Each edge function is evaluated from
the edge's endpoints taken in a fixed (lexicographic) order, so that the two triangles of a shared
edge get exactly opposite values and no sample falls between them (watertight). Depth is
perspective-correct (1/z is affine in the image). Ties in depth go to the lower triangle index,
which makes the image independent of the tiling.

Shading is deferred to the winning triangle of each sample: **smooth vertex normals** (the sum of
the adjacent faces' area vectors, i.e. area-weighted face normals, normalised), interpolated with
perspective-correct barycentric weights and normalised (where that gives zero, the face's normal).

Not drawn: triangles with any vertex at camera depth <= :data:`~fhm.render._kernels.NEAR`
(behind or on the camera plane: skipped whole, not clipped; a camera in front of the whole head
never meets one, and a camera inside a closed head sees none of it) and degenerate triangles (zero area in the image: points, lines, edge-on). A mesh
with none left (or no faces) gives the background alone.

Tiles: for a tile camera (``camera.window``, ``fhm render --tiles``) the vertices are projected
in the full image's pixel frame and the samples are placed by their full-image pixel index, so a
tile's pixels are bit for bit the untiled image's (``fastmath`` is off in these kernels).
"""

from __future__ import annotations

import math
import weakref
from typing import NamedTuple

import numba  # noqa: TID251 (this module's kernels belong in _kernels.py: move them there when wiring it in)
import numpy as np

from .._numba import JIT, PARALLEL
from ..camera import Camera
from ..errors import ValidationError
from ..model import Head
from ._kernels import NEAR

__all__ = ["mesh_head_image", "mesh_head_lit", "RASTER_TILE"]

RASTER_TILE = 16
"""Side (pixels) of the screen tiles the rasterizer bins triangles into and runs in parallel over."""

_INLINE = {**JIT, "inline": "always"}


# --------------------------------------------------------------------------------------------
# kernels
# --------------------------------------------------------------------------------------------
@numba.njit(**JIT)
def _project_vertices(vertices, basis, focal, cx, cy, out):
    """``out[p]`` = (pixel x, pixel y (y down), camera depth z) of vertex p; NaN pixels when z <= NEAR.

    (Serial, like :func:`_triangle_boxes`: a fraction of a millisecond for a 50k-face head, less
    than waking the threads costs on a busy machine.)"""
    for p in range(vertices.shape[0]):
        dx = vertices[p, 0] - basis[0, 0]
        dy = vertices[p, 1] - basis[0, 1]
        dz = vertices[p, 2] - basis[0, 2]
        x = dx * basis[1, 0] + dy * basis[1, 1] + dz * basis[1, 2]
        y = dx * basis[2, 0] + dy * basis[2, 1] + dz * basis[2, 2]
        z = dx * basis[3, 0] + dy * basis[3, 1] + dz * basis[3, 2]
        out[p, 2] = z
        if z > NEAR:
            scale = focal / z
            out[p, 0] = cx + x * scale
            out[p, 1] = cy - y * scale
        else:
            out[p, 0] = np.nan
            out[p, 1] = np.nan


@numba.njit(**JIT)
def _vertex_normals(vertices, faces, out):
    """``out`` (V, 3): unit area-weighted vertex normals (sum of the faces' ``(v1 - v0) x (v2 - v0)``);
    zero where that sum is zero (an unused vertex, or faces that cancel)."""
    out[:, :] = 0.0
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        ux, uy, uz = vertices[b, 0] - vertices[a, 0], vertices[b, 1] - vertices[a, 1], vertices[b, 2] - vertices[a, 2]
        vx, vy, vz = vertices[c, 0] - vertices[a, 0], vertices[c, 1] - vertices[a, 1], vertices[c, 2] - vertices[a, 2]
        nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        for k in (a, b, c):
            out[k, 0] += nx
            out[k, 1] += ny
            out[k, 2] += nz
    for p in range(out.shape[0]):
        n = math.sqrt(out[p, 0] ** 2 + out[p, 1] ** 2 + out[p, 2] ** 2)
        if n > 0.0:
            out[p, 0] /= n
            out[p, 1] /= n
            out[p, 2] /= n


@numba.njit(**JIT)
def _triangle_boxes(proj, faces, x0, y0, width, height, cull, out):
    """``out[f]`` = (j0, i0, j1, i1): the output pixels (columns j0..j1, rows i0..i1, inclusive) that
    triangle f's samples can lie in, the image's pixel (x0 + j, y0 + i); j0 > j1 when it is not drawn
    (a vertex behind the near plane, non-finite, zero area in the image, outside the image, or,
    with ``cull``, facing away: clockwise seen from the camera)."""
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        out[f, 0], out[f, 1], out[f, 2], out[f, 3] = 1, 1, 0, 0
        if not (proj[a, 2] > NEAR and proj[b, 2] > NEAR and proj[c, 2] > NEAR):
            continue
        ax, ay, bx, by, cx, cy = proj[a, 0], proj[a, 1], proj[b, 0], proj[b, 1], proj[c, 0], proj[c, 1]
        area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)  # < 0: counter-clockwise on screen (y down)
        if not (np.isfinite(area) and area != 0.0) or (cull and area > 0.0):
            continue
        xmin, xmax = min(ax, bx, cx), max(ax, bx, cx)
        ymin, ymax = min(ay, by, cy), max(ay, by, cy)
        if not (xmax >= x0 and ymax >= y0 and xmin < x0 + width and ymin < y0 + height):
            continue
        out[f, 0] = 0 if xmin < x0 else int(math.floor(xmin)) - x0
        out[f, 1] = 0 if ymin < y0 else int(math.floor(ymin)) - y0
        out[f, 2] = width - 1 if xmax >= x0 + width else int(math.floor(xmax)) - x0
        out[f, 3] = height - 1 if ymax >= y0 + height else int(math.floor(ymax)) - y0


@numba.njit(**JIT)
def _bin_triangles(boxes, ntx, nty):
    """``(tile_start (T + 1,), tile_faces)``: the triangles whose box touches tile t are
    ``tile_faces[tile_start[t]:tile_start[t + 1]]``, in increasing order."""
    nt = ntx * nty
    start = np.zeros(nt + 1, np.int64)
    for f in range(boxes.shape[0]):
        if boxes[f, 0] > boxes[f, 2]:
            continue
        for ty in range(boxes[f, 1] // RASTER_TILE, boxes[f, 3] // RASTER_TILE + 1):
            for tx in range(boxes[f, 0] // RASTER_TILE, boxes[f, 2] // RASTER_TILE + 1):
                start[ty * ntx + tx + 1] += 1
    for t in range(nt):
        start[t + 1] += start[t]
    fill = start[:nt].copy()
    out = np.empty(start[nt], np.int32)
    for f in range(boxes.shape[0]):
        if boxes[f, 0] > boxes[f, 2]:
            continue
        for ty in range(boxes[f, 1] // RASTER_TILE, boxes[f, 3] // RASTER_TILE + 1):
            for tx in range(boxes[f, 0] // RASTER_TILE, boxes[f, 2] // RASTER_TILE + 1):
                t = ty * ntx + tx
                out[fill[t]] = f
                fill[t] += 1
    return start, out


@numba.njit(**_INLINE)
def _edge(px, py, qx, qy, orient):
    """(ax, ay, dx, dy, sign) of the edge p -> q, from its endpoints in lexicographic order, so that
    the edge q -> p gets exactly the opposite edge function ``sign (dx (y - ay) - dy (x - ax))``;
    ``orient`` (+-1) turns it positive inside a triangle of either winding."""
    if px < qx or (px == qx and py <= qy):
        return px, py, qx - px, qy - py, orient
    return qx, qy, px - qx, py - qy, -orient


@numba.njit(**_INLINE)
def _setup(proj, faces, f):
    """The three edge functions of triangle f (opposite vertices 0, 1, 2; >= 0 inside) and its vertices' 1/z."""
    a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
    ax, ay, bx, by, cx, cy = proj[a, 0], proj[a, 1], proj[b, 0], proj[b, 1], proj[c, 0], proj[c, 1]
    orient = 1.0 if (bx - ax) * (cy - ay) - (by - ay) * (cx - ax) > 0.0 else -1.0
    e0 = _edge(bx, by, cx, cy, orient)
    e1 = _edge(cx, cy, ax, ay, orient)
    e2 = _edge(ax, ay, bx, by, orient)
    return e0, e1, e2, 1.0 / proj[a, 2], 1.0 / proj[b, 2], 1.0 / proj[c, 2]


@numba.njit(**_INLINE)
def _row(e, y):
    """The part of edge function e that depends on y alone (see :func:`_col`)."""
    return e[2] * (y - e[1])


@numba.njit(**_INLINE)
def _col(e, r, x):
    """Edge function e at (x, y) from its row part ``r = _row(e, y)``: ``sign (dx (y - ay) - dy (x - ax))``."""
    return e[4] * (r - e[3] * (x - e[0]))


@numba.njit(**_INLINE)
def _eval(e, x, y):
    return _col(e, _row(e, y), x)


@numba.njit(**_INLINE)
def _shade(vertices, faces, normals, f, b0, b1, b2, lights, weights, ambient):
    """``ambient + sum_l weights[l] max(0, n . lights[l])`` with n the vertex normals of triangle f
    interpolated with weights (b0, b1, b2) (the face normal where that vanishes)."""
    a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
    nx = b0 * normals[a, 0] + b1 * normals[b, 0] + b2 * normals[c, 0]
    ny = b0 * normals[a, 1] + b1 * normals[b, 1] + b2 * normals[c, 1]
    nz = b0 * normals[a, 2] + b1 * normals[b, 2] + b2 * normals[c, 2]
    nl = math.sqrt(nx * nx + ny * ny + nz * nz)
    if not nl > 0.0:
        ux, uy, uz = vertices[b, 0] - vertices[a, 0], vertices[b, 1] - vertices[a, 1], vertices[b, 2] - vertices[a, 2]
        vx, vy, vz = vertices[c, 0] - vertices[a, 0], vertices[c, 1] - vertices[a, 1], vertices[c, 2] - vertices[a, 2]
        nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        nl = math.sqrt(nx * nx + ny * ny + nz * nz)
    shade = ambient
    if nl > 0.0:
        inv = 1.0 / nl
        for li in range(lights.shape[0]):
            cos_l = (nx * lights[li, 0] + ny * lights[li, 1] + nz * lights[li, 2]) * inv
            if cos_l > 0.0:
                shade += weights[li] * cos_l
    return shade


@numba.njit(**JIT)
def _draw_tile(t, zb, fb, vertices, faces, normals, proj, boxes, tile_start, tile_faces, ntx, x0, y0, samples,
               lights, weights, skin_rgb, ambient, background_rgb, opaque_background, out_rgba, out_depth, out_cover):
    """Rasterize and shade screen tile t (its pixels only) with the z-buffer ``zb`` and winning triangles ``fb``."""
    height, width = out_rgba.shape[0], out_rgba.shape[1]
    s = samples
    inv_s = 1.0 / s
    row = RASTER_TILE * s
    n = s * s
    ti0, tj0 = (t // ntx) * RASTER_TILE, (t % ntx) * RASTER_TILE
    ti1, tj1 = min(ti0 + RASTER_TILE, height), min(tj0 + RASTER_TILE, width)
    for k in range(row * row):
        zb[k] = np.inf
        fb[k] = -1
    for q in range(tile_start[t], tile_start[t + 1]):  # in increasing order: ties go to the first triangle
        f = tile_faces[q]
        e0, e1, e2, iz0, iz1, iz2 = _setup(proj, faces, f)
        for i in range(max(boxes[f, 1], ti0), min(boxes[f, 3] + 1, ti1)):
            for si in range(s):
                y = (i + y0) + (si + 0.5) * inv_s
                base = ((i - ti0) * s + si) * row - tj0 * s
                r0, r1, r2 = _row(e0, y), _row(e1, y), _row(e2, y)
                for j in range(max(boxes[f, 0], tj0), min(boxes[f, 2] + 1, tj1)):
                    for sj in range(s):
                        x = (j + x0) + (sj + 0.5) * inv_s
                        w0 = _col(e0, r0, x)
                        w1 = _col(e1, r1, x)
                        w2 = _col(e2, r2, x)
                        if w0 < 0.0 or w1 < 0.0 or w2 < 0.0:
                            continue
                        sw = w0 + w1 + w2
                        if sw == 0.0:
                            continue
                        z = sw / (w0 * iz0 + w1 * iz1 + w2 * iz2)  # 1/z is affine in the image
                        k = base + j * s + sj
                        if z < zb[k]:
                            zb[k] = z
                            fb[k] = f
    last = -1  # the triangle whose setup (e0 ... iz2) is at hand
    e0, e1, e2, iz0, iz1, iz2 = _setup(proj, faces, tile_faces[tile_start[t]])
    for i in range(ti0, ti1):
        for j in range(tj0, tj1):
            r = g = b = 0.0
            hits = 0
            zmin = np.inf
            for si in range(s):
                y = (i + y0) + (si + 0.5) * inv_s
                for sj in range(s):
                    k = ((i - ti0) * s + si) * row + (j - tj0) * s + sj
                    f = fb[k]
                    if f < 0:
                        continue
                    hits += 1
                    zmin = min(zmin, zb[k])
                    x = (j + x0) + (sj + 0.5) * inv_s
                    if f != last:
                        e0, e1, e2, iz0, iz1, iz2 = _setup(proj, faces, f)
                        last = f
                    p0, p1, p2 = _eval(e0, x, y) * iz0, _eval(e1, x, y) * iz1, _eval(e2, x, y) * iz2
                    inv = 1.0 / (p0 + p1 + p2)  # perspective-correct barycentrics p / (p0 + p1 + p2)
                    shade = _shade(vertices, faces, normals, f, p0 * inv, p1 * inv, p2 * inv, lights, weights, ambient)
                    r += shade * skin_rgb[0]
                    g += shade * skin_rgb[1]
                    b += shade * skin_rgb[2]
            alpha = hits / n
            rest = 1.0 - alpha if opaque_background else 0.0
            out_rgba[i, j, 0] = r / n + rest * background_rgb[0]
            out_rgba[i, j, 1] = g / n + rest * background_rgb[1]
            out_rgba[i, j, 2] = b / n + rest * background_rgb[2]
            out_rgba[i, j, 3] = 1.0 if opaque_background else alpha
            out_depth[i, j] = zmin if hits else np.inf
            out_cover[i, j] = alpha


@numba.njit(**JIT)
def _empty_tile(t, ntx, background_rgb, opaque_background, out_rgba, out_depth, out_cover):
    """Screen tile t without a triangle: the background (or transparent black), depth inf, cover 0."""
    height, width = out_rgba.shape[0], out_rgba.shape[1]
    ti0, tj0 = (t // ntx) * RASTER_TILE, (t % ntx) * RASTER_TILE
    for i in range(ti0, min(ti0 + RASTER_TILE, height)):
        for j in range(tj0, min(tj0 + RASTER_TILE, width)):
            for c in range(3):
                out_rgba[i, j, c] = background_rgb[c] if opaque_background else 0.0
            out_rgba[i, j, 3] = 1.0 if opaque_background else 0.0
            out_depth[i, j] = np.inf
            out_cover[i, j] = 0.0


@numba.njit(**PARALLEL)
def _raster(vertices, faces, normals, proj, boxes, tile_start, tile_faces, tile_order, ntx, x0, y0, samples, lights,
            weights, skin_rgb, ambient, background_rgb, opaque_background, zbuf, fbuf, out_rgba, out_depth, out_cover):
    """Rasterize and shade the binned triangles (see the module notes): RGBA (premultiplied; over the
    opaque ``background_rgb`` with alpha 1 when ``opaque_background``), depth and cover per pixel.

    Worker w (one ``prange`` iteration of ``zbuf.shape[0]``) draws tiles ``tile_order[w::workers]``
    with its own z-buffer ``zbuf[w]`` ((TILE samples)^2 float64) and winning triangles ``fbuf[w]``
    (int32); a tile writes only its own pixels.
    """
    workers = zbuf.shape[0]
    for w in numba.prange(workers):
        for o in range(w, tile_order.shape[0], workers):
            t = tile_order[o]
            if tile_start[t] == tile_start[t + 1]:
                _empty_tile(t, ntx, background_rgb, opaque_background, out_rgba, out_depth, out_cover)
            else:
                _draw_tile(t, zbuf[w], fbuf[w], vertices, faces, normals, proj, boxes, tile_start, tile_faces, ntx,
                           x0, y0, samples, lights, weights, skin_rgb, ambient, background_rgb, opaque_background,
                           out_rgba, out_depth, out_cover)


# --------------------------------------------------------------------------------------------
# the renderer's entry points
# --------------------------------------------------------------------------------------------
def _vector(name: str, value, shape) -> np.ndarray:
    v = np.asarray(value, np.float64)
    try:
        v = v.reshape(shape)
    except ValueError:
        raise ValidationError(f"must have shape {shape}, got {v.shape}", attribute=name) from None
    if not np.isfinite(v).all():
        raise ValidationError("must be finite", attribute=name)
    return v


def _directions(name: str, value) -> np.ndarray:
    d = _vector(name, value, (-1, 3))
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    if not (norm > 0).all():
        raise ValidationError("needs non-zero directions", attribute=name)
    return np.ascontiguousarray(d / norm)


class _Mesh(NamedTuple):
    """What the rasterizer reads of a head, derived once per head (:func:`_mesh`)."""

    vertices: np.ndarray  # (V, 3) float64
    faces: np.ndarray  # (F, 3) int64
    normals: np.ndarray  # (V, 3) float64 unit area-weighted vertex normals
    closed: bool  # closed, coherently oriented and outward: faces turned away are hidden


_MESHES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _is_closed(vertices: np.ndarray, faces: np.ndarray) -> bool:
    """True when every directed edge of ``faces`` occurs once and its reverse once (a closed, coherently
    oriented surface) and the enclosed volume is positive (faces counter-clockwise seen from outside)."""
    if not len(faces):
        return False
    n = np.int64(len(vertices))
    a, b = faces.ravel(), np.roll(faces, -1, axis=1).ravel()
    forward, backward = np.sort(a * n + b), np.sort(b * n + a)
    if not np.array_equal(forward, backward) or (np.diff(forward) == 0).any():
        return False
    v = vertices - vertices.mean(axis=0)
    return float(np.einsum("ij,ij->", v[faces[:, 0]], np.cross(v[faces[:, 1]], v[faces[:, 2]]))) > 0.0


def _mesh(head) -> _Mesh:
    """The rasterizer's arrays of ``head`` (anything with ``vertices`` (V, 3) and ``faces`` (F, 3)),
    cached per :class:`~fhm.model.Head` (whose arrays are read-only)."""
    try:
        return _MESHES[head]
    except (KeyError, TypeError):
        pass
    vertices = np.ascontiguousarray(np.asarray(head.vertices, np.float64).reshape(-1, 3))
    faces = np.ascontiguousarray(np.asarray(head.faces, np.int64).reshape(-1, 3))
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValidationError(f"vertex indices must lie in [0, {len(vertices)})", attribute="faces")
    if not np.isfinite(vertices).all():
        raise ValidationError("must be finite", attribute="vertices")
    normals = np.empty_like(vertices)
    _vertex_normals(vertices, faces, normals)
    mesh = _Mesh(vertices, faces, normals, _is_closed(vertices, faces))
    if isinstance(head, Head):
        _MESHES[head] = mesh
    return mesh


def _draw(head, camera: Camera, samples, lights, weights, skin_rgb, ambient, background):
    """The rasterizer behind :func:`mesh_head_image` and :func:`mesh_head_lit`: ``head``'s triangles
    shaded ``ambient + sum_l weights[l] max(0, n . lights[l])`` times ``skin_rgb``."""
    if isinstance(samples, bool) or int(samples) != samples or samples < 1:
        raise ValidationError(f"must be an integer >= 1, got {samples!r}", attribute="samples")
    samples = int(samples)
    h, w = camera.height, camera.width
    x0, y0 = (int(camera.window[0]), int(camera.window[1])) if camera.window is not None else (0, 0)
    opaque = background is not None
    background = _vector("background", background if opaque else (0.0, 0.0, 0.0), (3,))
    skin_rgb = _vector("skin_rgb", skin_rgb, (3,))
    mesh = _mesh(head)

    proj = np.empty((len(mesh.vertices), 3), np.float64)
    # the full image's pixel frame (a tile's cx + x0 is the untiled cx exactly: both are integers or halves)
    _project_vertices(mesh.vertices, camera.basis, float(camera.focal_px), float(camera.cx + x0),
                      float(camera.cy + y0), proj)
    boxes = np.empty((len(mesh.faces), 4), np.int64)
    _triangle_boxes(proj, mesh.faces, x0, y0, w, h, mesh.closed, boxes)
    ntx, nty = -(-w // RASTER_TILE), -(-h // RASTER_TILE)
    tile_start, tile_faces = _bin_triangles(boxes, ntx, nty)
    # the tiles by decreasing work, dealt out in turn to one worker per thread
    tile_order = np.argsort(-np.diff(tile_start), kind="stable")
    workers = max(1, min(numba.get_num_threads(), len(tile_order)))
    side = RASTER_TILE * samples
    zbuf = np.empty((workers, side * side), np.float64)
    fbuf = np.empty((workers, side * side), np.int32)
    rgba = np.empty((h, w, 4), np.float32)
    depth = np.empty((h, w), np.float32)
    cover = np.empty((h, w), np.float32)
    _raster(mesh.vertices, mesh.faces, mesh.normals, proj, boxes, tile_start, tile_faces, tile_order, ntx, x0, y0, samples,
            lights, np.ascontiguousarray(weights, np.float64), skin_rgb, float(ambient), background, opaque, zbuf,
            fbuf, rgba, depth, cover)
    return rgba, depth, cover


def mesh_head_image(head, camera: Camera, *, samples: int = 2, light, skin_rgb, ambient: float, diffuse: float,
                    background) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mesh ``head`` over the background, Lambert-shaded: the mesh twin of the ellipsoid path
    (:func:`fhm.render._kernels.head_ellipsoid` as ``pipeline._background`` calls it).

    Parameters
    ----------
    head : fhm.model.Head
        Its triangles (``vertices``, ``faces``) are drawn whether or not it carries an ellipsoid.
    camera : Camera
        A tile camera (``camera.window``) draws those pixels of the untiled image, bit for bit.
    samples : int
        ``samples`` x ``samples`` stratified samples per pixel.
    light : (3,) array_like
        Direction towards the light (normalised here).
    skin_rgb : (3,) array_like
        Linear RGB of the skin.
    ambient, diffuse : float
        A sample's colour is ``(ambient + diffuse max(0, n . light)) skin_rgb``, n the interpolated
        smooth vertex normal (see the module notes).
    background : (3,) array_like or None
        Opaque linear RGB behind the head (alpha 1 everywhere), or None: transparent (alpha = cover).

    Returns
    -------
    rgba : (H, W, 4) float32
        Premultiplied linear RGBA: the mean of the samples' colours (misses 0) plus
        ``(1 - cover) background`` when the background is opaque.
    depth : (H, W) float32
        Camera depth (along ``camera.forward``) of the nearest head surface over the pixel's samples;
        inf where no sample meets the head.
    cover : (H, W) float32
        Fraction of the pixel's samples that meet the head.

    Examples
    --------
    >>> from fhm.model import Head
    >>> from fhm.camera import Camera
    >>> head = Head.ellipsoid((0.075, 0.095, 0.09), rings=24, segments=48)
    >>> rgba, depth, cover = mesh_head_image(head, Camera.paper(32, 32), light=(0, 0, 1), skin_rgb=(1, 1, 1),
    ...                                      ambient=0.25, diffuse=0.75, background=None)
    >>> float(cover[10, 16]), round(float(depth[10, 16]), 2), float(rgba[0, 0, 3]), float(depth[0, 0])
    (1.0, 0.89, 0.0, inf)
    """
    return _draw(head, camera, samples, _directions("light", light),
                 np.array([float(diffuse)]), skin_rgb, ambient, background)


def mesh_head_lit(head, camera: Camera, *, samples: int = 2, dirs, power, skin_rgb, environment: float,
                  background) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mesh ``head`` of the physical mode (:class:`~fhm.render.shading.PhysicalShading`): the mesh
    twin of :func:`fhm.render._kernels.head_ellipsoid_lit`, **without hair shadows** (the deep opacity
    maps do not attenuate the light on a mesh head yet; the hair still shadows itself).

    A Lambert reflector of reflectance ``skin_rgb`` under the directional lights ``dirs`` (L, 3)
    (towards each light; normalised here) of irradiance ``power`` (L,), plus a constant environment:
    a sample's colour is ``(environment + sum_l power[l] max(0, n . dirs[l]) / pi) skin_rgb``
    (``environment`` the scalar the ellipsoid kernel takes as ``ambient``: the mean environment
    radiance). ``background`` (3,) is opaque (the physical path passes its background, or the
    environment's colour), or None for a transparent one. Everything else, outputs included, is
    :func:`mesh_head_image`'s.
    """
    dirs = _directions("dirs", dirs) if np.size(dirs) else np.zeros((0, 3))
    power = _vector("power", power, (-1,))
    if len(power) != len(dirs):
        raise ValidationError(f"{len(dirs)} directions but {len(power)} irradiances", attribute="power")
    return _draw(head, camera, samples, dirs, power / math.pi, skin_rgb, environment,
                 background)
