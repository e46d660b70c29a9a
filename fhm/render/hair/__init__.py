"""Hair fibre scattering of Chiang et al. 2016, the NumPy reference (the oracle of :mod:`._kernels`).

The model is the one of Chiang, Bitterli, Tappan and Burley, "A Practical and Controllable Hair
and Fur Model for Production Path Tracing" (EGSR 2016, Computer Graphics Forum 35(4)), as
pbrt-v3 (``src/materials/hair.cpp``, ``HairBSDF``) and Mitsuba 3 (``src/bsdfs/hair.cpp``, plugin
``hair``) implement it: a smooth dielectric cylinder of index ``eta`` with an absorbing interior,
rough along and around the fibre, with tilted cuticle scales.

Conventions
-----------
All vectors are world-space unit vectors: ``tangent`` t runs along the fibre (root to tip), ``wo``
points from the fibre towards the eye and ``wi`` from the fibre towards the light. The
longitudinal angle theta of a direction w is measured from the plane normal to t
(``sin theta = w . t``); its azimuth phi is the angle about t, right-handed (counter-clockwise
seen from the tip), from any reference direction normal to t: only ``phi = phi_i - phi_o``
enters. The offset ``h`` in [-1, 1] says where across the fibre the eye ray hits it: the surface
normal there is the projection of wo onto the plane normal to t rotated by ``-gamma_o`` about t,
``gamma_o = asin(h)``, so the mirror (R) lobe leaves at ``phi = -2 gamma_o``.

:func:`fsum` is the lobe sum ``sum_p Mp Ap Np`` - pbrt's ``f(wo, wi)`` times ``|cos theta_i|`` of
its local frame, the value Mitsuba's ``eval`` returns - so a fibre lit by a directional light of
irradiance E (on a plane facing the light) has radiance ``L = E fsum`` towards the eye, and for
``sigma_a = 0`` the integral of fsum over all wi of the sphere is 1 (white furnace), for any
roughness and tilt.

Lobes
-----
p = 0 (R, reflection), 1 (TT, transmission), 2 (TRT, one internal reflection) and the residual
p = 3 (all longer paths, azimuthally uniform):

- longitudinal ``Mp`` (d'Eon et al. 2011): with ``a = cos theta_i cos theta_o / v`` and
  ``b = sin theta_i sin theta_o / v``, ``Mp = exp(-b) I0(a) / (2 v sinh(1 / v))``, evaluated as
  ``exp(log I0(a) - b - log(2 v sinh(1/v)))`` (safe at any roughness). Variances from beta_m:
  ``v0 = (0.726 beta_m + 0.812 beta_m^2 + 3.7 beta_m^20)^2``, ``v1 = v0 / 4``, ``v2 = v3 = 4 v0``.
  The cuticle tilt alpha rotates theta_o inside Mp for p = 0, 1, 2 by +2 alpha, -alpha and
  -4 alpha (pbrt's sin/cos 2^k alpha recurrence; ``|cos|`` of the rotated angle), so the R
  highlight sits at ``theta_i = -theta_o - 2 alpha``, shifted towards the root, and TT, TRT at
  ``-theta_o + alpha``, ``-theta_o + 4 alpha``, towards the tip (Marschner et al. 2003: scales
  tilt the surface normal towards the root). Rotating theta_o, as pbrt-v4 and Mitsuba 3 do
  (pbrt-v3's ``hair.cpp`` rotates theta_i by the same angles), keeps every Mp normalised over
  wi: the white furnace holds at any tilt. Mitsuba 3 (and pbrt-v4) shift R towards their
  +tangent: Mitsuba's ``hair``, given a shading frame with y along -t and the normal of h (it
  reads h off the angle between wo and the normal), evaluates this fsum;
- attenuation ``Ap``: f the unpolarised Fresnel reflectance at ``cos theta_o cos gamma_o``;
  ``A0 = f``, ``A1 = (1 - f)^2 T``, ``A2 = A1 T f``, ``A3 = A2 T f / (1 - T f)``, with the
  transmittance of one chord ``T = exp(-sigma_a 2 cos gamma_t / cos theta_t)``,
  ``sin theta_t = sin theta_o / eta``, ``sin gamma_t = h / eta'`` and Bravais' modified index
  ``eta' = sqrt(eta^2 - sin^2 theta_o) / cos theta_o``;
- azimuthal ``Np``: the logistic of scale ``s = sqrt(pi/8) (0.265 beta_n + 1.194 beta_n^2 +
  5.372 beta_n^22)`` trimmed to [-pi, pi], at ``phi - Phi_p`` wrapped to [-pi, pi], with
  ``Phi_p = 2 p gamma_t - 2 gamma_o + p pi``; ``N3 = 1 / (2 pi)``.

Absorption (per unit fibre radius): from melanin concentrations
``sigma_a = eumelanin (0.419, 0.697, 1.37) + pheomelanin (0.187, 0.4, 1.05)``; from a desired
colour c (Chiang et al. §4.2, the colour of a multiply scattering hair volume)
``sigma_a = (ln c / (5.969 - 0.215 beta_n + 2.532 beta_n^2 - 10.73 beta_n^3 + 5.574 beta_n^4 +
0.245 beta_n^5))^2``.

>>> import numpy as np
>>> from fhm.render import hair
>>> t = np.array([0.0, 1.0, 0.0])                   # fibre along +y
>>> wo = np.array([0.0, 0.0, 1.0])                  # eye in front
>>> wi = np.array([0.0, -np.sin(0.2), np.cos(0.2)])  # light 0.2 rad below the plane normal to t
>>> sigma_a = hair.sigma_a_from_melanin(1.3, 0.2)
>>> f = hair.fsum(wo, wi, t, 0.0, sigma_a, 0.3, 0.3, 2.0, 1.55)
>>> f.shape, bool((f > 0).all())
((3,), True)
>>> hair.albedo(0.4, np.zeros(3), 0.3, 0.3, 2.0, 1.55).round(6).tolist()  # white furnace
[1.0, 1.0, 1.0]
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["P_MAX", "EUMELANIN_SIGMA_A", "PHEOMELANIN_SIGMA_A", "sigma_a_from_melanin", "sigma_a_from_color",
           "color_from_sigma_a",
           "longitudinal_variances", "azimuthal_scale", "offsets", "fsum", "fiber_response", "albedo", "back_scattering",
           "albedo_table"]

P_MAX = 3
"""Lobes p = 0 .. P_MAX - 1 are explicit (R, TT, TRT); p = P_MAX sums all longer paths."""

EUMELANIN_SIGMA_A = np.array([0.419, 0.697, 1.37])
"""Absorption (RGB, per unit fibre radius) of a unit concentration of eumelanin (d'Eon et al. 2011)."""

PHEOMELANIN_SIGMA_A = np.array([0.187, 0.4, 1.05])
"""Absorption (RGB, per unit fibre radius) of a unit concentration of pheomelanin."""

_SQRT_PI_OVER_8 = math.sqrt(math.pi / 8.0)
_LOG_I0_SWITCH = 25.0
"""log I0 by its power series below, by its asymptotic expansion at and above (both ~1e-16 relative)."""
_I0_SERIES = np.array([1.0 / math.factorial(k) ** 2 for k in range(42)])
"""Coefficients 1 / (k!)^2 of I0(x) = sum_k (x^2 / 4)^k / (k!)^2 (42 terms: 1e-17 relative at x = 25)."""
_I0_ASYMPTOTIC = np.cumprod([1.0] + [(2 * k - 1) ** 2 / (8.0 * k) for k in range(1, 19)])
"""Coefficients c_k of I0(x) ~ e^x / sqrt(2 pi x) sum_k c_k x^-k (19 terms: 3e-17 relative at x = 25)."""
_TINY = 1e-300


def sigma_a_from_melanin(eumelanin: float, pheomelanin: float) -> np.ndarray:
    """Absorption (3,) of a fibre with the given eumelanin and pheomelanin concentrations.

    >>> sigma_a_from_melanin(1.0, 0.0).tolist()
    [0.419, 0.697, 1.37]
    >>> sigma_a_from_melanin(1.3, 0.2).round(4).tolist()
    [0.5821, 0.9861, 1.991]
    """
    return max(float(eumelanin), 0.0) * EUMELANIN_SIGMA_A + max(float(pheomelanin), 0.0) * PHEOMELANIN_SIGMA_A


def sigma_a_from_color(rgb, beta_n: float) -> np.ndarray:
    """Absorption (3,) giving (approximately) the colour ``rgb`` to a volume of hair (Chiang et al. §4.2).

    ``rgb`` is linear, clipped to [1e-6, 1]; white gives no absorption, darker channels absorb more.

    >>> sigma_a_from_color([1.0, 1.0, 1.0], 0.3).tolist()
    [0.0, 0.0, 0.0]
    >>> s = sigma_a_from_color([0.5, 0.3, 0.1], 0.3)
    >>> bool(s[0] < s[1] < s[2])
    True
    """
    c = np.clip(np.asarray(rgb, np.float64), 1e-6, 1.0)
    return (np.log(c) / _color_scale(beta_n)) ** 2


def _color_scale(beta_n: float) -> float:
    """Chiang et al.'s polynomial in the azimuthal roughness relating absorption to a volume's colour."""
    b = float(beta_n)
    return 5.969 - 0.215 * b + 2.532 * b**2 - 10.73 * b**3 + 5.574 * b**4 + 0.245 * b**5


def color_from_sigma_a(sigma_a, beta_n: float) -> np.ndarray:
    """The colour of a volume of hair whose fibres absorb ``sigma_a``: ``exp(-sqrt(sigma_a) d(beta_n))``,
    the inverse of :func:`sigma_a_from_color` (Chiang et al. 2016's fit).

    >>> np.round(color_from_sigma_a(sigma_a_from_color([0.5, 0.3, 0.1], 0.3), 0.3), 12).tolist()
    [0.5, 0.3, 0.1]
    """
    return np.exp(-np.sqrt(np.maximum(np.asarray(sigma_a, np.float64), 0.0)) * _color_scale(beta_n))


def longitudinal_variances(beta_m: float) -> np.ndarray:
    """Variances v_p (P_MAX + 1,) of the longitudinal lobes for roughness ``beta_m`` in (0, 1].

    >>> longitudinal_variances(0.3).round(5).tolist()
    [0.08461, 0.02115, 0.33844, 0.33844]
    """
    b = float(beta_m)
    if not 0.0 < b <= 1.0:
        raise ValueError(f"beta_m must be in (0, 1], got {beta_m}")
    v0 = (0.726 * b + 0.812 * b**2 + 3.7 * b**20) ** 2
    return np.array([v0, 0.25 * v0, 4.0 * v0, 4.0 * v0])


def azimuthal_scale(beta_n: float) -> float:
    """Scale s of the azimuthal logistic for roughness ``beta_n`` in (0, 1].

    >>> round(azimuthal_scale(0.3), 5)
    0.11716
    """
    b = float(beta_n)
    if not 0.0 < b <= 1.0:
        raise ValueError(f"beta_n must be in (0, 1], got {beta_n}")
    return _SQRT_PI_OVER_8 * (0.265 * b + 1.194 * b**2 + 5.372 * b**22)


def offsets(n_h: int) -> np.ndarray:
    """The n_h stratified midpoint offsets ``h_k = -1 + (2k + 1) / n_h`` across the fibre.

    >>> offsets(4).tolist()
    [-0.75, -0.25, 0.25, 0.75]
    """
    if n_h < 1:
        raise ValueError(f"n_h must be >= 1, got {n_h}")
    return -1.0 + (2.0 * np.arange(n_h) + 1.0) / n_h


def _tilt(alpha_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """sin and cos of 2^k alpha, k = 0, 1, 2 (pbrt's recurrence from alpha)."""
    sin2k = np.empty(3)
    cos2k = np.empty(3)
    sin2k[0] = math.sin(math.radians(float(alpha_deg)))
    cos2k[0] = math.sqrt(max(0.0, 1.0 - sin2k[0] ** 2))
    for k in (1, 2):
        sin2k[k] = 2.0 * cos2k[k - 1] * sin2k[k - 1]
        cos2k[k] = cos2k[k - 1] ** 2 - sin2k[k - 1] ** 2
    return sin2k, cos2k


def _tilted(sin_t, cos_t, p: int, sin2k, cos2k):
    """(sin, |cos|) of theta rotated for lobe p: +2 alpha (R), -alpha (TT), -4 alpha (TRT), 0 beyond."""
    if p == 0:
        s, c = sin_t * cos2k[1] + cos_t * sin2k[1], cos_t * cos2k[1] - sin_t * sin2k[1]
    elif p == 1:
        s, c = sin_t * cos2k[0] - cos_t * sin2k[0], cos_t * cos2k[0] + sin_t * sin2k[0]
    elif p == 2:
        s, c = sin_t * cos2k[2] - cos_t * sin2k[2], cos_t * cos2k[2] + sin_t * sin2k[2]
    else:
        s, c = sin_t, cos_t
    return s, np.abs(c)


def _log_i0(x):
    """log of the modified Bessel function I0 at x >= 0 (array), to ~1e-16 relative.

    Below 25 the power series in ``x^2 / 4`` (:data:`_I0_SERIES`), above it
    ``x - log(2 pi x) / 2`` plus the log of the asymptotic series in ``1 / x``
    (:data:`_I0_ASYMPTOTIC`), both by Horner's rule.
    """
    x = np.asarray(x, np.float64)
    small = np.minimum(x, _LOG_I0_SWITCH)
    q = 0.25 * small * small
    series = np.full_like(x, _I0_SERIES[-1])
    for c in _I0_SERIES[-2::-1]:
        series = series * q + c
    big = np.maximum(x, _LOG_I0_SWITCH)
    inv = 1.0 / big
    tail = np.full_like(x, _I0_ASYMPTOTIC[-1])
    for c in _I0_ASYMPTOTIC[-2::-1]:
        tail = tail * inv + c
    asymptotic = big - 0.5 * np.log(2.0 * math.pi * big) + np.log(tail)
    return np.where(x < _LOG_I0_SWITCH, np.log(series), asymptotic)


def _log_mp_norm(v: float) -> float:
    """log(2 v sinh(1 / v)), the log normalisation of Mp, without overflow at small v."""
    return 1.0 / v + math.log(v) + math.log1p(-math.exp(-2.0 / v))


def _mp(sin_i, cos_i, sin_o, cos_o, v: float):
    """d'Eon et al.'s longitudinal lobe of variance v (normalised: int Mp cos theta_i d theta_i = 1)."""
    return np.exp(_log_i0(cos_i * cos_o / v) - sin_i * sin_o / v - _log_mp_norm(v))


def _fresnel(cos_i, eta: float):
    """Unpolarised Fresnel reflectance of a dielectric of relative index eta > 1 entered at cos_i."""
    cos_i = np.clip(cos_i, 0.0, 1.0)
    sin_t = np.sqrt(1.0 - cos_i * cos_i) / eta
    cos_t = np.sqrt(np.maximum(0.0, 1.0 - sin_t * sin_t))
    r_par = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    r_perp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    return 0.5 * (r_par * r_par + r_perp * r_perp)


def _fibre_geometry(sin_o, cos_o, h, eta: float):
    """(f, gamma_o, gamma_t, chord): Fresnel at the entry, the azimuthal angles, the relative chord length.

    ``sin gamma_t = h / eta'`` is evaluated as ``h cos theta_o / sqrt(eta^2 - sin^2 theta_o)`` (no
    division by cos theta_o); the chord ``2 cos gamma_t / cos theta_t`` multiplies sigma_a in T.
    """
    h = np.clip(h, -1.0, 1.0)
    cos_gamma_o = np.sqrt(1.0 - h * h)
    f = _fresnel(cos_o * cos_gamma_o, eta)
    sin_gamma_t = h * cos_o / np.sqrt(eta * eta - sin_o * sin_o)
    cos_gamma_t = np.sqrt(np.maximum(0.0, 1.0 - sin_gamma_t * sin_gamma_t))
    sin_t = sin_o / eta
    cos_t = np.sqrt(1.0 - sin_t * sin_t)
    return f, np.arcsin(h), np.arcsin(sin_gamma_t), 2.0 * cos_gamma_t / cos_t


def _attenuation(f, chord, sigma_a):
    """A_p (..., P_MAX + 1, 3) from the Fresnel term f (...), the chord (...) and sigma_a (..., 3)."""
    f = f[..., None]
    trans = np.exp(-np.asarray(sigma_a, np.float64) * chord[..., None])
    a0 = np.broadcast_to(f, trans.shape)
    a1 = (1.0 - f) ** 2 * trans
    a2 = a1 * trans * f
    a3 = a2 * trans * f / np.maximum(1.0 - trans * f, _TINY)
    return np.stack([a0, a1, a2, a3], axis=-2)


def _np(dphi, p: int, s: float, gamma_o, gamma_t):
    """Trimmed logistic lobe p at azimuth difference dphi (p < P_MAX)."""
    x = dphi - (2.0 * p * gamma_t - 2.0 * gamma_o + p * math.pi)
    x = np.abs(np.mod(x + math.pi, 2.0 * math.pi) - math.pi)
    e = np.exp(-x / s)
    return e / (s * (1.0 + e) ** 2) / math.tanh(0.5 * math.pi / s)


def _unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _angles(wo, wi, tangent):
    """sin/cos theta of wo and wi and their azimuth difference phi_i - phi_o about the tangent."""
    t = _unit(tangent)
    wo = _unit(wo)
    wi = _unit(wi)
    sin_o = np.clip(np.sum(wo * t, axis=-1), -1.0, 1.0)
    sin_i = np.clip(np.sum(wi * t, axis=-1), -1.0, 1.0)
    cos_o = np.sqrt(1.0 - sin_o * sin_o)
    cos_i = np.sqrt(1.0 - sin_i * sin_i)
    # phi_i - phi_o: angle from wo's projection to wi's about t (frame free)
    x = np.sum(wo * wi, axis=-1) - sin_o * sin_i
    y = np.sum(t * np.cross(wo, wi), axis=-1)
    return sin_o, cos_o, sin_i, cos_i, np.arctan2(y, x)


def _check(eta: float):
    if not float(eta) > 1.0:
        raise ValueError(f"eta must be > 1, got {eta}")


def fsum(wo, wi, tangent, h, sigma_a, beta_m: float, beta_n: float, alpha_deg: float, eta: float) -> np.ndarray:
    """The lobe sum ``sum_p Mp Ap Np`` (..., 3) of a fibre (see the module docstring for the conventions).

    Parameters
    ----------
    wo, wi, tangent : (..., 3) float
        Directions towards the eye and the light, and the fibre's tangent (normalised here);
        leading dimensions broadcast together and with ``h``.
    h : (...) float
        Offset across the fibre in [-1, 1].
    sigma_a : (3,) or (..., 3) float
        Absorption per unit fibre radius (:func:`sigma_a_from_melanin`, :func:`sigma_a_from_color`).
    beta_m, beta_n : float
        Longitudinal and azimuthal roughness in (0, 1].
    alpha_deg : float
        Cuticle scale tilt (degrees).
    eta : float
        Index of refraction of the fibre (> 1; 1.55 for keratin).

    >>> t, wo = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    >>> mirror = fsum(wo, wo, t, 0.0, np.full(3, 1e3), 0.3, 0.3, 0.0, 1.55)  # only R survives
    >>> bool(np.allclose(mirror, mirror[0]))
    True
    """
    _check(eta)
    sin_o, cos_o, sin_i, cos_i, dphi = _angles(wo, wi, tangent)
    h = np.asarray(h, np.float64)
    sin_o, cos_o, sin_i, cos_i, dphi, h = np.broadcast_arrays(sin_o, cos_o, sin_i, cos_i, dphi, h)
    v = longitudinal_variances(beta_m)
    s = azimuthal_scale(beta_n)
    sin2k, cos2k = _tilt(alpha_deg)
    f, gamma_o, gamma_t, chord = _fibre_geometry(sin_o, cos_o, h, float(eta))
    a = _attenuation(f, chord, sigma_a)
    out = np.zeros(a.shape[:-2] + (3,))
    for p in range(P_MAX):
        sin_op, cos_op = _tilted(sin_o, cos_o, p, sin2k, cos2k)
        mn = _mp(sin_i, cos_i, sin_op, cos_op, v[p]) * _np(dphi, p, s, gamma_o, gamma_t)
        out += a[..., p, :] * mn[..., None]
    out += a[..., P_MAX, :] * (_mp(sin_i, cos_i, sin_o, cos_o, v[P_MAX]) / (2.0 * math.pi))[..., None]
    return out


def fiber_response(wo, wi, tangent, sigma_a, beta_m: float, beta_n: float, alpha_deg: float, eta: float,
                   n_h: int = 8) -> np.ndarray:
    """Mean (..., 3) of :func:`fsum` over the n_h stratified offsets :func:`offsets` (a pixel covering the fibre).

    >>> t, wo = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    >>> wi = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])  # light at the eye, light behind the fibre
    >>> r = fiber_response(wo, wi, t, sigma_a_from_melanin(0.3, 0.0), 0.3, 0.3, 2.0, 1.55)
    >>> r.shape, bool((r[1] > r[0]).all())  # forward scattering (TT) dominates for blond hair
    ((2, 3), True)
    """
    h = offsets(n_h)
    wo = np.asarray(wo, np.float64)[..., None, :]
    wi = np.asarray(wi, np.float64)[..., None, :]
    tangent = np.asarray(tangent, np.float64)[..., None, :]
    sigma_a = np.asarray(sigma_a, np.float64)[..., None, :]
    return fsum(wo, wi, tangent, h, sigma_a, beta_m, beta_n, alpha_deg, eta).mean(axis=-2)


def back_scattering(a_f, a_b):
    """Zinke et al. 2008's local back-scattering A_b (elementwise) of fibres that scatter the fraction
    ``a_f`` of the light reaching them forward and ``a_b`` backward: ``A_1 + A_3``, the light
    back-scattered once and three times after any number of forward scatterings on the way there and
    back, ``A_1 = a_b a_f^2 / (1 - a_f^2)`` and ``A_3 = a_b^3 a_f^2 / (1 - a_f^2)^3``; 0 where
    ``a_f >= 1`` (a medium that does not absorb).

    >>> round(float(back_scattering(0.5, 0.1)), 6)  # 0.1 0.25 / 0.75 + 0.001 0.25 / 0.421875
    0.033926
    """
    a_f, a_b = np.asarray(a_f, np.float64), np.asarray(a_b, np.float64)
    q = 1.0 - a_f * a_f
    ok = q > 1e-6
    q = np.where(ok, q, 1.0)
    return np.where(ok, a_b * a_f * a_f / q + a_b ** 3 * a_f * a_f / q ** 3, 0.0)


def albedo(theta_o: float, sigma_a, beta_m: float, beta_n: float, alpha_deg: float, eta: float, n_h: int = 8,
           n_theta: int = 1024, n_phi: int = 1024) -> np.ndarray:
    """Directional albedo (3,): the integral of :func:`fiber_response` over all wi, eye at theta_o.

    What the fibre reflects of a uniform white environment (single scattering off this fibre).
    The lobes are separable (Mp depends on theta only, Ap and Np on theta_o, h and phi), so the
    integral over the sphere ``d omega = cos theta_i d theta_i d phi`` is, per lobe, the product of
    a midpoint rule over theta_i in [-pi/2, pi/2] (n_theta nodes) of ``Mp cos theta_i`` and a
    periodic midpoint rule over phi (n_phi nodes) of Np, times Ap; averaged over n_h offsets.
    Both rules resolve the narrowest lobes of beta_m, beta_n >= 0.05 to far better than 1 %.
    Every (tilted) Mp and Np integrates to 1, so the result is in fact ``mean_h sum_p Ap``:
    independent of alpha and even in theta_o; the quadrature checks rather than assumes it.

    >>> a = albedo(0.3, sigma_a_from_melanin(1.3, 0.2), 0.3, 0.3, 2.0, 1.55)
    >>> bool((0 < a).all() and (a < 1).all() and a[0] > a[2])
    True
    """
    _check(eta)
    v = longitudinal_variances(beta_m)
    s = azimuthal_scale(beta_n)
    sin2k, cos2k = _tilt(alpha_deg)
    sin_o, cos_o = math.sin(theta_o), math.cos(theta_o)
    theta_i = -0.5 * math.pi + math.pi * (np.arange(n_theta) + 0.5) / n_theta
    sin_i, cos_i = np.sin(theta_i), np.cos(theta_i)
    d_theta = math.pi / n_theta
    m = np.empty(P_MAX + 1)  # int Mp cos theta_i d theta_i per lobe
    for p in range(P_MAX + 1):
        sin_op, cos_op = _tilted(sin_o, cos_o, p, sin2k, cos2k)
        m[p] = np.sum(_mp(sin_i, cos_i, sin_op, cos_op, v[p]) * cos_i) * d_theta
    h = offsets(n_h)
    f, gamma_o, gamma_t, chord = _fibre_geometry(np.full_like(h, sin_o), np.full_like(h, cos_o), h, float(eta))
    a = _attenuation(f, chord, np.broadcast_to(np.asarray(sigma_a, np.float64), (n_h, 3)))  # (n_h, 4, 3)
    phi = -math.pi + 2.0 * math.pi * (np.arange(n_phi) + 0.5) / n_phi
    n_int = np.empty((n_h, P_MAX + 1))
    for p in range(P_MAX):
        n_int[:, p] = _np(phi[None, :], p, s, gamma_o[:, None], gamma_t[:, None]).sum(axis=1) * (2.0 * math.pi / n_phi)
    n_int[:, P_MAX] = 1.0
    return np.einsum("kpc,p,kp->c", a, m, n_int) / n_h


def albedo_table(sigma_a, beta_m: float, beta_n: float, alpha_deg: float, eta: float, n_h: int = 8,
                 n_theta_o: int = 33, n_theta: int = 1024, n_phi: int = 1024) -> tuple[np.ndarray, np.ndarray]:
    """(theta_o (n_theta_o,), albedo (n_theta_o, 3)): :func:`albedo` on a uniform grid of [-pi/2, pi/2].

    For interpolation (``np.interp`` per channel); the ends are the grazing directions along the fibre.

    >>> th, a = albedo_table(np.zeros(3), 0.3, 0.3, 0.0, 1.55, n_theta_o=5)
    >>> th.round(3).tolist(), bool(np.allclose(a, 1.0, atol=0.01))
    ([-1.571, -0.785, 0.0, 0.785, 1.571], True)
    """
    theta_o = np.linspace(-0.5 * math.pi, 0.5 * math.pi, n_theta_o)
    table = np.stack([albedo(float(t), sigma_a, beta_m, beta_n, alpha_deg, eta, n_h, n_theta, n_phi)
                      for t in theta_o])
    return theta_o, table
