"""NumPy twin of :func:`fhm.animate._kernels.step_frame`: the documented slow path and the tests' oracle.

Same results as the kernel, written as whole-array NumPy over all guides at once (the sweeps along a
guide are sequential by nature, so the loops run over points, not guides). Same arguments too, except
that the per-guide constants the kernel takes packed (:func:`fhm.animate._kernels.pack_guides`) come
here as they are: ``rest``, ``seglen``, ``bendlen``, ``restore``, ``amp``, ``phase``.
It is an independent implementation of the same step, in float64; it agrees with the kernel to
float64 rounding (far below float32 resolution), not bit for bit. The animation benchmark times
the two against each other.
"""

from __future__ import annotations

import numpy as np

from ._kernels import (
    DENSITY_FLOOR,
    MAX_SEGMENT_SAMPLES,
    MIDPOINT_ONLY,
    SDF_PUSH_ITERATIONS,
    SEGMENT_ITERATIONS,
    SEGMENT_LIFT,
)


def _dot(a, b):
    return np.einsum("bi,bi->b", a, b)[:, None]


def _level(q, center, inv_radii):
    y = (q - center) * inv_radii
    return np.einsum("bi,bi->b", y, y)


def _project_out(q, center, radii, inv_radii):
    y = (q - center) * inv_radii
    n = np.sqrt(_dot(y, y))
    with np.errstate(divide="ignore", invalid="ignore"):
        out = center + y / n * radii
    return np.where(n > 0, out, center + np.array([0.0, radii[1], 0.0]))


def _extend(parent, q, length):
    """``q`` moved along ``q - parent`` to distance ``length`` from ``parent`` (unchanged where they coincide)."""
    r = q - parent
    n = np.sqrt(_dot(r, r))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(n > 0, parent + r * (length / n), q), n


def _segment_out(a, f, length, center, radii, inv_radii):
    """End points ``f`` of segments ``a -> f`` that dip into the ellipsoid, turned about ``a`` onto its tangent cone."""
    A = (a - center) * inv_radii
    D = (f - a) * inv_radii
    ad = _dot(A, D)
    dd = _dot(D, D)
    aa = _dot(A, A)
    with np.errstate(divide="ignore", invalid="ignore"):
        dips = (ad < 0.0) & (-ad < dd) & (aa - ad * ad / dd < 1.0)
        if not dips.any():
            return f
        rho = np.sqrt(aa)
        n = A / rho
        u = D / np.sqrt(dd)
        e = u - _dot(u, n) * n
        en = np.sqrt(_dot(e, e))
        k = np.argmin(np.abs(n), axis=1)  # the axis least aligned with n (the first on ties, as the kernel)
        axis = np.eye(3)[k]
        straight = axis - np.take_along_axis(n, k[:, None], axis=1) * n
        e = np.where(en > 1e-12, e, straight)
        e = e / np.sqrt(_dot(e, e))
        sin_a = np.minimum(1.0, 1.0 / rho)
        cos_a = np.sqrt(np.maximum(0.0, 1.0 - sin_a * sin_a))
        w = (sin_a * e - cos_a * n) * radii
        moved = a + w * (length / np.sqrt(_dot(w, w)))
    return np.where(dips, moved, f)


def sdf_lookup(grid, origin, spacing, q):
    """Trilinear signed distance (N,) and its gradient (N, 3) at the points ``q`` (N, 3), as
    :func:`fhm.generate._kernels.sdf_lookup_xyz` (clamped to the grid's box, the distance to the box added)."""
    n = np.asarray(grid.shape)
    f = (q - origin) / spacing
    c = np.minimum(np.maximum(f, 0.0), n - 1.0)
    i = np.minimum(c.astype(np.int64), n - 2)
    t = c - i
    x, y, z = i[:, 0], i[:, 1], i[:, 2]
    c000, c100, c010, c110 = grid[x, y, z], grid[x + 1, y, z], grid[x, y + 1, z], grid[x + 1, y + 1, z]
    c001, c101, c011, c111 = grid[x, y, z + 1], grid[x + 1, y, z + 1], grid[x, y + 1, z + 1], grid[x + 1, y + 1, z + 1]
    tx, ty, tz = t[:, 0], t[:, 1], t[:, 2]
    c00 = c000 + tx * (c100 - c000)
    c10 = c010 + tx * (c110 - c010)
    c01 = c001 + tx * (c101 - c001)
    c11 = c011 + tx * (c111 - c011)
    c0 = c00 + ty * (c10 - c00)
    c1 = c01 + ty * (c11 - c01)
    d = c0 + tz * (c1 - c0)
    dx0 = (c100 - c000) + ty * ((c110 - c010) - (c100 - c000))
    dx1 = (c101 - c001) + ty * ((c111 - c011) - (c101 - c001))
    dy0, dy1 = c10 - c00, c11 - c01
    g = np.stack([(dx0 + tz * (dx1 - dx0)) / spacing, (dy0 + tz * (dy1 - dy0)) / spacing, (c1 - c0) / spacing], 1)
    o = (f - c) * spacing
    extra = np.sqrt(_dot(o, o))[:, 0]
    out = extra > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(out, d + extra, d)
        g = np.where(out[:, None], o / extra[:, None], g)
    return d, g


def _sdf_push(f, d, g, margin):
    gn = np.sqrt(_dot(g, g))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(gn > 0, f + (margin - d)[:, None] / gn * g, f)


def _mesh_collide(a, da, f, length, grid, origin, spacing, margin, iterations, sample_spacing, full=True):
    """Model steps 4b', 4c' (:func:`fhm.animate._kernels._mesh_lanes`) on every guide's segment a -> f at once:
    (new f, its distance). ``full`` False tests each segment's midpoint alone (a frame's substeps but its
    last, :data:`~fhm.animate._kernels.MIDPOINT_ONLY`)."""
    d, g = sdf_lookup(grid, origin, spacing, f)
    # 4b'. slide the points inside the collision surface, then the push wins
    active = d < margin
    for _ in range(iterations):
        if not active.any():
            break
        moved, _n = _extend(a, _sdf_push(f, d, g, margin), length)
        f = np.where(active[:, None], moved, f)
        d2, g2 = sdf_lookup(grid, origin, spacing, f)
        d, g = np.where(active, d2, d), np.where(active[:, None], g2, g)
        active &= d < margin
    for _ in range(SDF_PUSH_ITERATIONS):
        if not active.any():
            break
        f = np.where(active[:, None], _sdf_push(f, d, g, margin), f)
        d2, g2 = sdf_lookup(grid, origin, spacing, f)
        d, g = np.where(active, d2, d), np.where(active[:, None], g2, g)
        active &= d < margin
    # 4c'. the segments the end distances do not rule out: sample, turn about a, re-extend
    near = da + d - length[:, 0] < 2.0 * margin
    if not near.any():
        return f, d
    n = np.clip(np.ceil(length[:, 0] / sample_spacing).astype(np.int64) - 1, 1, MAX_SEGMENT_SAMPLES)
    if not full:
        n = np.ones_like(n)  # the midpoint: t = 1 / 2
    active = near.copy()
    turned = np.zeros_like(near)
    for _ in range(SEGMENT_ITERATIONS):
        worst = np.full(len(f), margin)
        wt = np.zeros(len(f))
        wg = np.zeros_like(f)
        for k in range(1, int(n[active].max(initial=0)) + 1):
            t = k / (n + 1.0)
            ds, gs = sdf_lookup(grid, origin, spacing, a + t[:, None] * (f - a))
            better = active & (k <= n) & (ds < worst)
            worst = np.where(better, ds, worst)
            wt = np.where(better, t, wt)
            wg = np.where(better[:, None], gs, wg)
        gn = np.sqrt(_dot(wg, wg))[:, 0]
        active &= (worst < margin) & (gn > 0)
        if not active.any():
            break
        with np.errstate(divide="ignore", invalid="ignore"):
            k = np.where(active, (margin + SEGMENT_LIFT - worst) / (wt * gn), 0.0)[:, None]
        moved, _n = _extend(a, f + k * wg, length)
        f = np.where(active[:, None], moved, f)
        turned |= active
    if turned.any():
        d2, g2 = sdf_lookup(grid, origin, spacing, f)
        d, g = np.where(turned, d2, d), np.where(turned[:, None], g2, g)
        active = turned & (d < margin)
        for _ in range(SDF_PUSH_ITERATIONS):
            if not active.any():
                break
            f = np.where(active[:, None], _sdf_push(f, d, g, margin), f)
            d2, g2 = sdf_lookup(grid, origin, spacing, f)
            d, g = np.where(active, d2, d), np.where(active[:, None], g2, g)
            active &= d < margin
    return f, d


def _stencil(x, origin, inv_h, box):
    """Per point (N, 3): the 8 flat cell indices (N, 8), weights (N, 8) and weight gradients (N, 8, 3) of its
    trilinear stencil in ``box``."""
    u = (x - origin) * inv_h
    f = np.floor(u)
    t = u - f
    i = f.astype(np.int64) - box[:3]
    corner = np.array([[a, b, c] for a in (0, 1) for b in (0, 1) for c in (0, 1)])  # (8, 3)
    w3 = np.where(corner[None], t[:, None, :], 1.0 - t[:, None, :])  # (N, 8, 3)
    dw = np.where(corner[None], inv_h, -inv_h)  # (1, 8, 3)
    w = w3.prod(axis=2)
    grad = np.stack([dw[..., 0] * w3[..., 1] * w3[..., 2], w3[..., 0] * dw[..., 1] * w3[..., 2],
                     w3[..., 0] * w3[..., 1] * dw[..., 2]], axis=2)
    ijk = i[:, None, :] + corner[None]
    cell = (ijk[..., 0] * box[4] + ijk[..., 1]) * box[5] + ijk[..., 2]
    return cell, w, grad


def grid_box(x, origin, inv_h):
    """(6,) int64 box (first cell, cell counts) of the lattice cells the stencils of ``x`` (..., 3) touch."""
    u = (x.reshape(-1, 3) - origin) * inv_h
    lo = np.floor(u.min(axis=0)).astype(np.int64)
    return np.concatenate([lo, np.floor(u.max(axis=0)).astype(np.int64) - lo + 2])


def density_sample(x, v, origin, inv_h, box):
    """Splat the points ``x`` (N, 3) with velocities ``v`` and sample at them: the density of the *other* points,
    its gradient (N, 3), and the grid's mass (N,) and momentum (N, 3) there."""
    cell, w, grad = _stencil(x, origin, inv_h, box)
    cells = int(np.prod(box[3:]))
    mass = np.bincount(cell.ravel(), w.ravel(), minlength=cells)
    mom = np.stack([np.bincount(cell.ravel(), (w * v[:, None, c]).ravel(), minlength=cells) for c in range(3)], 1)
    rho = (w * mass[cell]).sum(axis=1) - (w * w).sum(axis=1)
    g = np.einsum("nk,nkc->nc", mass[cell], grad) - np.einsum("nk,nkc->nc", w, grad)
    return rho, g, (w * mass[cell]).sum(axis=1), np.einsum("nk,nkc->nc", w, mom[cell])


def _volume(x, v, rest_density, origin, inv_h, dt, volume, friction):
    """The volume term's velocity change, in place (points 1 .. P - 1 of every guide)."""
    b, p = x.shape[:2]
    box = grid_box(x, origin, inv_h)
    rho, g, mass, mom = density_sample(x.reshape(-1, 3), v.reshape(-1, 3), origin, inv_h, box)
    rho, g, mass, mom = rho.reshape(b, p), g.reshape(b, p, 3), mass.reshape(b, p), mom.reshape(b, p, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        if friction > 0.0:
            blend = np.where((mass > 0)[..., None], mom / mass[..., None] - v, 0.0)
            v[:, 1:] += friction * blend[:, 1:]
        push = np.where((rho > rest_density) & (rho > 0.0),
                        dt * volume * (1.0 - rest_density / rho) / np.maximum(rho, DENSITY_FLOOR), 0.0)
    v[:, 1:] -= push[:, 1:, None] * g[:, 1:]


def step_frame(x, v, rest, seglen, bendlen, restore, amp, phase, wind, table, dt, bend_stiffness, ftl_damping, decay,
               center, radii, collide, collide_iterations, out, shift, volume=0.0, friction=0.0, rest_density=None,
               origin=None, inv_h=1.0, box=None, grid=None, sdf_grid=None, sdf_origin=None, sdf_spacing=1.0,
               sdf_collide=False, margin=0.0, sample_spacing=1.0, sdf_bound=None):
    """Advance every guide by one frame in place and write it to ``out`` (see
    :func:`fhm.animate._kernels.step_frame_parallel` for the arguments, and the module docstring for the
    per-guide ones; ``box`` and ``grid`` are the kernel's scratch and ``sdf_bound`` its look-up cache, not
    used)."""
    n_pts = x.shape[1]
    n_gust = phase.shape[2] // 2
    inv_radii = 1.0 / radii
    dt2 = dt * dt
    # 0. the volume term: the grid over all guides, once per frame (changes the velocities)
    if volume != 0.0 or friction != 0.0:
        _volume(x, v, rest_density, origin, inv_h, dt * table.shape[0], volume, friction)
    for s in range(table.shape[0]):
        # 1. predict under the wind, 2. pull towards the rest pose
        g = np.ones(amp.shape)
        for j in range(n_gust):
            g += table[s, 1 + 2 * j] * phase[:, :, 2 * j] + table[s, 2 + 2 * j] * phase[:, :, 2 * j + 1]
        m = amp * table[s, 0] * np.maximum(g, 0.0) * dt2
        q = x + dt * v + m[:, :, None] * wind
        p = q + restore[:, :, None] * (rest - q)
        p[:, 0] = rest[:, 0]
        d = np.zeros_like(p)
        # 3. bending: (i, i + 2) distance constraints, one Gauss-Seidel pass
        if bend_stiffness > 0.0:
            for i in range(n_pts - 2):
                r = p[:, i + 2] - p[:, i]
                n = np.sqrt(_dot(r, r))
                with np.errstate(divide="ignore", invalid="ignore"):
                    k = np.where(n > 0, bend_stiffness * (n - bendlen[:, i, None]) / n, 0.0)
                if i == 0:
                    p[:, 2] -= k * r
                else:
                    p[:, i] += 0.5 * k * r
                    p[:, i + 2] -= 0.5 * k * r
        # 4. follow the leader and collision, root -> tip
        if sdf_collide:
            dist = sdf_lookup(sdf_grid, sdf_origin, sdf_spacing, p[:, 0])[0]
        for i in range(n_pts - 1):
            L = seglen[:, i, None]
            q = p[:, i + 1].copy()
            f, n = _extend(p[:, i], q, L)
            f = np.where(n > 0, f, p[:, i] + (rest[:, i + 1] - rest[:, i]) * (L / seglen[:, i, None]))
            d[:, i + 1] = f - q
            if collide:
                active = _level(f, center, inv_radii) < 1.0
                if active.any():
                    for _ in range(collide_iterations):
                        moved, _n = _extend(p[:, i], _project_out(f, center, radii, inv_radii), L)
                        f = np.where(active[:, None], moved, f)
                        active &= _level(f, center, inv_radii) < 1.0
                        if not active.any():
                            break
                    if active.any():
                        f = np.where(active[:, None], _project_out(f, center, radii, inv_radii), f)
                f = _segment_out(p[:, i], f, L, center, radii, inv_radii)
            if sdf_collide:
                f, dist = _mesh_collide(p[:, i], dist, f, L, sdf_grid, sdf_origin, sdf_spacing, margin,
                                        collide_iterations, sample_spacing,
                                        full=s == table.shape[0] - 1 or not MIDPOINT_ONLY)
            p[:, i + 1] = f
        # 5. velocities, DFTL correction, damping
        vel = (p - x) / dt
        vel[:, :-1] -= ftl_damping * d[:, 1:] / dt
        vel[:, 0] = 0.0
        v[:] = vel * decay
        x[:, 1:] = p[:, 1:]
    out[...] = x
    shift[:] = np.linalg.norm(x - rest, axis=-1).sum(axis=1)
