"""The paper head's scalp: hairline, blue-noise root sampling and per-root area shares.

Positions on the ellipsoid are described by the unit vector ``u`` with ``p = center + radii * u``
("normalised coordinates"), by its azimuth ``atan2(u_x, u_z)`` (0 = the face, +Z; +-pi = the
back) and its elevation ``asin(u_y)``. The scalp is where the elevation lies above a hairline
curve of the azimuth (:func:`hairline_elevation`): high over the forehead, receding at the
temples, down to the sideburns, up over the ears and low at the nape.

Roots (:func:`sample_roots`) are blue noise: a dense, seeded, jittered Fibonacci lattice of
candidates on the scalp, each carrying its share of the surface area, is thinned by farthest-point
sampling to exactly the requested count (deterministic: it starts at the candidate nearest the
crown, ties broken by index). Each candidate also records its nearest chosen root, which gives
every root its Voronoi cell's area - the "local density" that decides how many hairs it grows.
"""

from __future__ import annotations

import numpy as np

from . import _kernels

__all__ = ["hairline_elevation", "in_scalp", "sample_roots", "largest_remainder", "farthest_point_sampling",
           "ellipsoid_normals", "azimuth_elevation"]

# (azimuth, elevation) of the hairline in degrees, |azimuth| from the face round to the nape.
HAIRLINE_DEG = np.array([
    (0.0, 34.0),     # middle of the forehead
    (25.0, 32.0),
    (45.0, 26.0),    # temple recession
    (60.0, 18.0),
    (72.0, 2.0),     # sideburn, in front of the ear
    (82.0, 4.0),
    (92.0, 14.0),    # over the ear
    (108.0, 14.0),
    (122.0, 0.0),    # behind the ear
    (140.0, -22.0),
    (160.0, -34.0),
    (180.0, -38.0),  # nape
])


def _hairline_table(n: int = 1440, smooth_deg: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    az = np.linspace(-180.0, 180.0, n, endpoint=False)
    el = np.interp(np.abs(az), HAIRLINE_DEG[:, 0], HAIRLINE_DEG[:, 1])
    # circular Gaussian smoothing so the curve has no kinks
    k = np.arange(-n // 2, n // 2) * (360.0 / n)
    ker = np.exp(-0.5 * (k / smooth_deg) ** 2)
    ker /= ker.sum()
    el = np.real(np.fft.ifft(np.fft.fft(el) * np.fft.fft(np.fft.ifftshift(ker))))
    return np.radians(az), np.radians(el)


_TABLE_AZ, _TABLE_EL = _hairline_table()


def azimuth_elevation(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth (0 = +Z face, +-pi = back, +pi/2 = +X) and elevation of unit vectors ``u`` (..., 3), radians."""
    u = np.asarray(u, np.float64)
    return np.arctan2(u[..., 0], u[..., 2]), np.arcsin(np.clip(u[..., 1], -1.0, 1.0))


def hairline_elevation(azimuth, jitter: np.ndarray | None = None) -> np.ndarray:
    """Elevation (radians) of the hairline at ``azimuth`` (radians), optionally plus a smooth jitter.

    ``jitter`` is (J, 3) rows of (amplitude radians, frequency, phase) summed as sinusoids of the
    azimuth - a small irregularity that makes the hairline look natural.
    """
    az = np.asarray(azimuth, np.float64)
    wrapped = (az + np.pi) % (2.0 * np.pi) - np.pi
    el = np.interp(wrapped, _TABLE_AZ, _TABLE_EL, period=2.0 * np.pi)
    if jitter is not None:
        for amp, freq, phase in jitter:
            el = el + amp * np.sin(freq * az + phase)
    return el


def in_scalp(u: np.ndarray, jitter: np.ndarray | None = None) -> np.ndarray:
    """True where the unit direction ``u`` (..., 3) lies on the scalp (above the hairline)."""
    az, el = azimuth_elevation(u)
    return el > hairline_elevation(az, jitter)


def ellipsoid_normals(u: np.ndarray, radii) -> np.ndarray:
    """Outward unit normals of the ellipsoid at normalised directions ``u`` (N, 3): normalize(u / radii)."""
    n = np.asarray(u, np.float64) / np.asarray(radii, np.float64)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _fibonacci_sphere(n: int, rng: np.random.Generator) -> np.ndarray:
    """n quasi-uniform unit vectors (a jittered, randomly rotated Fibonacci lattice)."""
    i = np.arange(n, dtype=np.float64) + rng.uniform(0.25, 0.75, n)
    y = 1.0 - 2.0 * i / n
    r = np.sqrt(np.clip(1.0 - y * y, 0.0, 1.0))
    phi = i * np.pi * (3.0 - np.sqrt(5.0)) + rng.uniform(0.0, 2.0 * np.pi)
    return np.stack([r * np.sin(phi), y, r * np.cos(phi)], axis=1)


def farthest_point_sampling(points: np.ndarray, n: int, start: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Greedy farthest-point subset of ``points`` (M, 3): each new point is the farthest from those chosen.

    Returns
    -------
    chosen : (n,) int64
        Indices into ``points``, in the order picked (the first is ``start``).
    nearest : (M,) int64
        For every point, the position in ``chosen`` of its nearest chosen point (its Voronoi cell).
    """
    pts = np.ascontiguousarray(points, np.float64)
    m = len(pts)
    if not 1 <= n <= m:
        raise ValueError(f"cannot pick {n} of {m} points")
    chosen = np.empty(n, np.int64)
    nearest = np.empty(m, np.int64)
    _kernels.farthest_point_sampling(pts, n, int(start), chosen, nearest)
    return chosen, nearest


def sample_roots(radii, center, n_roots: int, rng: np.random.Generator, *, candidates_per_root: int = 16,
                 jitter: np.ndarray | None = None) -> dict:
    """Blue-noise roots on the scalp of an ellipsoid, with each root's Voronoi area.

    Parameters
    ----------
    radii, center : (3,) float
        The head ellipsoid.
    n_roots : int
        Exactly this many roots are returned.
    rng : numpy.random.Generator
        Seeds the candidate lattice (rotation and jitter).
    candidates_per_root : int
        Oversampling factor of the candidates.
    jitter : (J, 3) float, optional
        Hairline irregularity (see :func:`hairline_elevation`).

    Returns
    -------
    dict with
        ``u`` (n, 3) float64 normalised directions of the roots; ``position`` (n, 3) float64
        points on the ellipsoid; ``normal`` (n, 3) float64 outward unit normals; ``area`` (n,)
        float64 Voronoi-cell area of each root (sums to the scalp area); ``scalp_area`` float.
    """
    radii = np.asarray(radii, np.float64)
    center = np.asarray(center, np.float64)
    # the scalp covers roughly 40 % of the sphere; size the lattice for the wanted oversampling
    n_sphere = int(candidates_per_root * n_roots / 0.4)
    u = _fibonacci_sphere(n_sphere, rng)
    keep = in_scalp(u, jitter)
    u = u[keep]
    # area element of the map u -> radii * u on the unit sphere: abc |u / radii| dA
    weight = (4.0 * np.pi / n_sphere) * np.prod(radii) * np.linalg.norm(u / radii, axis=1)
    pos = center + radii * u
    start = int(np.argmax(u[:, 1]))  # the crown
    chosen, nearest = farthest_point_sampling(pos, n_roots, start)
    sites = pos[chosen]
    area = np.bincount(nearest, weights=weight, minlength=n_roots)
    ur = u[chosen]
    return {"u": ur, "position": sites, "normal": ellipsoid_normals(ur, radii), "area": area,
            "scalp_area": float(weight.sum())}


def largest_remainder(weights, total: int, minimum: int = 0) -> np.ndarray:
    """Integers proportional to ``weights`` that sum to exactly ``total`` (Hamilton's method).

    Each entry gets ``minimum`` first; the rest, ``total - minimum * n``, is split by the
    weights: floors of the quotas, then one more to the largest fractional remainders (ties by
    index, so the result is deterministic).

    Returns
    -------
    (n,) int64
    """
    w = np.asarray(weights, np.float64)
    n = len(w)
    rest = total - minimum * n
    if rest < 0 or not (w >= 0).all() or w.sum() <= 0:
        raise ValueError("cannot split total with these weights and minimum")
    quota = rest * w / w.sum()
    base = np.floor(quota).astype(np.int64)
    short = rest - int(base.sum())
    order = np.lexsort((np.arange(n), -(quota - base)))
    base[order[:short]] += 1
    return base + minimum
