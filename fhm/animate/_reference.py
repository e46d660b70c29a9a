"""NumPy twin of :func:`fhm.animate._kernels.step_frame`: the documented slow path and the tests' oracle.

Same arguments and results as the kernel, written as whole-array NumPy over all guides at once
(the sweeps along a guide are sequential by nature, so the loops run over points, not guides).
It is an independent implementation of the same step, in float64; it agrees with the kernel to
float64 rounding (far below float32 resolution), not bit for bit. The animation benchmark times
the two against each other.
"""

from __future__ import annotations

import numpy as np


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


def step_frame(x, v, rest, seglen, bendlen, restore, amp, phase, wind, table, dt, bend_stiffness, ftl_damping, decay,
               center, radii, collide, collide_iterations, out, shift):
    """Advance every guide by one frame in place and write it to ``out`` (see the kernel for the arguments)."""
    n_pts = x.shape[1]
    n_gust = phase.shape[2] // 2
    inv_radii = 1.0 / radii
    dt2 = dt * dt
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
            p[:, i + 1] = f
        # 5. velocities, DFTL correction, damping
        vel = (p - x) / dt
        vel[:, :-1] -= ftl_damping * d[:, 1:] / dt
        vel[:, 0] = 0.0
        v[:] = vel * decay
        x[:, 1:] = p[:, 1:]
    out[...] = x
    shift[:] = np.linalg.norm(x - rest, axis=-1).sum(axis=1)
