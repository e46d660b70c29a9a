"""Numba kernels of the mesh-head rasterizer (:mod:`fhm.render.mesh_head`, whose module notes
describe the method): vertex projection, normals, triangle boxes and tile bins, and the
per-tile z-buffered drawing and shading."""

from __future__ import annotations

import math

import numba
import numpy as np

from ..._numba import JIT, PARALLEL
from .._kernels import NEAR, _view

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
        _, _, _, x, y, z = _view(vertices, p, basis)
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
