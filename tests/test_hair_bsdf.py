"""The hair fibre model of Chiang et al. 2016 (fhm.render.hair): oracle, numba kernel, energy, lobes, Mitsuba 3."""

import math

import numpy as np
import pytest

from fhm.render import hair
from fhm.render.hair import _kernels as HK

ETA = 1.55


def _units(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _frame(t):
    """Two unit vectors completing the unit vector t to a right-handed orthonormal frame (u, w, t)."""
    t = np.asarray(t, np.float64)
    a = np.array([1.0, 0.0, 0.0]) if abs(t[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(a, t)
    u /= np.linalg.norm(u)
    return u, np.cross(t, u)


def _sphere(t, n_theta, n_phi):
    """Midpoint-rule directions (n_theta, n_phi, 3) over the sphere about t and their solid angles."""
    u, w = _frame(t)
    theta = -0.5 * np.pi + np.pi * (np.arange(n_theta) + 0.5) / n_theta
    phi = 2.0 * np.pi * (np.arange(n_phi) + 0.5) / n_phi
    ct, st = np.cos(theta)[:, None, None], np.sin(theta)[:, None, None]
    d = ct * (np.cos(phi)[None, :, None] * u + np.sin(phi)[None, :, None] * w) + st * np.asarray(t)
    weight = np.cos(theta)[:, None] * (np.pi / n_theta) * (2.0 * np.pi / n_phi) * np.ones(n_phi)
    return d, weight


def _integral(f, weight):
    return np.einsum("ijc,ij->c", f, weight)


# (a) the kernel computes the oracle's fiber_response -------------------------------------------------------------


@pytest.mark.parametrize("n_h", [1, 5, 8])
def test_kernel_matches_the_oracle(n_h):
    rng = np.random.default_rng(2016 + n_h)
    cases = 0
    for _ in range(6):
        beta_m, beta_n = rng.uniform(0.1, 0.9, 2)
        alpha = rng.uniform(0.0, 5.0)
        n_seg, n_light = 40, 2
        tangents = (_units(rng, n_seg) * rng.uniform(0.2, 3.0, (n_seg, 1))).astype(np.float32)  # any length
        views = _units(rng, n_seg).astype(np.float32)
        lights = _units(rng, n_light)
        sigma = np.stack([hair.sigma_a_from_melanin(*rng.uniform(0.0, 3.0, 2)) for _ in range(4)])
        index = rng.integers(0, 4, n_seg).astype(np.int32)
        out = np.empty((n_seg, n_light, 3), np.float32)
        HK.fiber_response_kernel(tangents, views, lights, sigma, index, beta_m, beta_n, math.radians(alpha), ETA, n_h,
                                 out)
        ref = hair.fiber_response(views.astype(np.float64)[:, None], lights[None], tangents.astype(np.float64)[:, None],
                                  sigma[index][:, None], beta_m, beta_n, alpha, ETA, n_h)
        assert np.isfinite(ref).all() and (ref >= 0).all()
        np.testing.assert_allclose(out, ref, rtol=1e-5, atol=1e-30)  # atol: float32's denormals
        cases += out.shape[0] * out.shape[1]
    assert cases == 480


@pytest.mark.parametrize("beta_n, eta", [(0.03, 1.55), (0.086, 1.55), (0.088, 1.05), (0.25, 1.01)])
def test_kernel_matches_the_oracle_at_sharp_azimuths(beta_n, eta):
    """Both ways of evaluating Np (one exp per logistic below s = 0.02, factored above) and indices near 1."""
    rng = np.random.default_rng(7)
    tangents = _units(rng, 64).astype(np.float32)
    views = _units(rng, 64).astype(np.float32)
    lights = _units(rng, 3)
    sigma = hair.sigma_a_from_melanin(0.4, 0.2)[None]
    out = np.empty((64, 3, 3), np.float32)
    HK.fiber_response_kernel(tangents, views, lights, sigma, np.zeros(64, np.int32), 0.15, beta_n, 0.05, eta, 8, out)
    ref = hair.fiber_response(views.astype(np.float64)[:, None], lights[None], tangents.astype(np.float64)[:, None],
                              sigma[0], 0.15, beta_n, math.degrees(0.05), eta)
    np.testing.assert_allclose(out, ref, rtol=1e-5, atol=1e-30)


def test_kernel_edge_cases():
    """Zero-length segments give 0; views along the fibre stay finite; one sigma row per segment."""
    t = np.array([[0, 0, 0], [0, 0, 1], [0, 0, 1], [1, 0, 0]], np.float32)
    v = np.array([[0, 0, 1], [0, 0, 1], [1, 0, 0], [0, 1, 0]], np.float32)
    lights = np.array([[0.0, 0.0, -1.0], [0.6, 0.0, 0.8]])
    sigma = np.array([[0.0, 0.0, 0.0], [5.0, 5.0, 5.0]])
    out = np.full((4, 2, 3), np.nan, np.float32)
    HK.fiber_response_kernel(t, v, lights, sigma, np.array([0, 1, 0, 1], np.int32), 0.3, 0.3, 0.03, ETA, 8, out)
    assert (out[0] == 0).all()
    assert np.isfinite(out).all() and (out >= 0).all()
    ref = hair.fiber_response(v[2:].astype(np.float64)[:, None], lights[None], t[2:].astype(np.float64)[:, None],
                              sigma[[0, 1]][:, None], 0.3, 0.3, math.degrees(0.03), ETA)
    np.testing.assert_allclose(out[2:], ref, rtol=1e-5, atol=1e-30)


# (b) white furnace: no absorption, everything scattered ----------------------------------------------------------


@pytest.mark.parametrize("beta_m, beta_n", [(0.1, 0.1), (0.2, 0.6), (0.4, 0.3), (0.7, 0.9), (0.9, 0.2)])
def test_white_furnace(beta_m, beta_n):
    """The integral of fsum over the sphere of wi is 1 (any wo, h and tilt), by a 360 x 720 midpoint rule."""
    rng = np.random.default_rng(int(100 * beta_m + 10 * beta_n))
    for _ in range(2):
        t, wo = _units(rng, 2)
        h, alpha = rng.uniform(-1.0, 1.0), rng.uniform(0.0, 5.0)
        wi, weight = _sphere(t, 360, 720)
        e = _integral(hair.fsum(wo, wi, t, h, np.zeros(3), beta_m, beta_n, alpha, ETA), weight)
        np.testing.assert_allclose(e, 1.0, atol=0.02)
        np.testing.assert_allclose(e, 1.0, atol=2e-3)  # the quadrature does far better than the 2 % asked
        theta_o = math.asin(float(np.clip(wo @ t, -1, 1)))
        np.testing.assert_allclose(hair.albedo(theta_o, np.zeros(3), beta_m, beta_n, alpha, ETA), 1.0, atol=1e-3)


# (c) absorption ---------------------------------------------------------------------------------------------------


def test_absorption_darkens_with_melanin():
    rows = [hair.albedo(0.3, hair.sigma_a_from_melanin(e, 0.0), 0.3, 0.4, 2.0, ETA) for e in (0.0, 0.2, 0.8, 2.0, 6.0)]
    a = np.array(rows)
    np.testing.assert_allclose(a[0], 1.0, atol=1e-3)
    assert (a[1:] < 1.0).all()
    assert (np.diff(a, axis=0) < 0).all()  # more eumelanin, less scattered, every channel
    assert (a[1:, 0] > a[1:, 1]).all() and (a[1:, 1] > a[1:, 2]).all()  # eumelanin absorbs blue most: brown
    assert a[-1].max() < 0.2  # dark hair keeps little more than its surface reflection


def test_albedo_is_the_integral_of_fiber_response():
    """albedo (separable 1-D rules) against a brute-force 2-D rule over the sphere of fiber_response."""
    t = np.array([0.0, 0.6, 0.8])
    theta_o = 0.5
    u, w = _frame(t)
    wo = math.cos(theta_o) * u + math.sin(theta_o) * t
    sigma = hair.sigma_a_from_melanin(0.5, 0.3)
    wi, weight = _sphere(t, 180, 360)
    brute = _integral(hair.fiber_response(wo, wi, t, sigma, 0.35, 0.45, 3.0, ETA, n_h=4), weight)
    np.testing.assert_allclose(hair.albedo(theta_o, sigma, 0.35, 0.45, 3.0, ETA, n_h=4), brute, rtol=0.01)
    assert (brute < 1).all()


def test_albedo_table():
    sigma = hair.sigma_a_from_melanin(0.8, 0.1)
    theta, a = hair.albedo_table(sigma, 0.3, 0.3, 2.0, ETA, n_theta_o=9, n_theta=256, n_phi=256)
    assert theta.shape == (9,) and a.shape == (9, 3)
    np.testing.assert_allclose(theta[[0, -1]], [-np.pi / 2, np.pi / 2])
    np.testing.assert_allclose(a, a[::-1], rtol=1e-4)  # Ap depends on cos theta_o only; every Mp integrates to 1
    _, untilted = hair.albedo_table(sigma, 0.3, 0.3, 0.0, ETA, n_theta_o=9, n_theta=256, n_phi=256)
    np.testing.assert_allclose(a, untilted, rtol=1e-4)  # the tilt moves light, it neither adds nor removes any
    assert (a[1:-1, 0] > a[1:-1, 2]).all() and (a[1:-1] < 1).all()
    np.testing.assert_allclose(a[[0, -1]], 1.0, atol=1e-3)  # seen end-on, the fibre mirrors everything (f = 1)


# (d) the lobes sit where the cuticle tilt puts them ---------------------------------------------------------------


def _scan(theta_o, azimuth, sigma_a, alpha, beta_m=0.1, beta_n=0.2):
    """theta_i (radians) of the maximum of fsum over wi at ``azimuth`` from wo about t (h = 0)."""
    t = np.array([0.0, 0.0, 1.0])
    wo = np.array([math.cos(theta_o), 0.0, math.sin(theta_o)])
    th = np.linspace(-1.5, 1.5, 30001)
    wi = np.stack([np.cos(th) * math.cos(azimuth), np.cos(th) * math.sin(azimuth), np.sin(th)], axis=-1)
    f = hair.fsum(wo, wi, t, 0.0, sigma_a, beta_m, beta_n, alpha, ETA)[:, 1]
    return th[np.argmax(f)]


@pytest.mark.parametrize("theta_o", [-0.5, 0.0, 0.3])
def test_r_lobe_peaks_at_the_mirror_shifted_towards_the_root(theta_o):
    """Opaque fibre (only R survives), light in wo's azimuth: the peak is at theta_i = -theta_o - 2 alpha."""
    opaque = np.full(3, 1e4)
    peaks = {a: _scan(theta_o, 0.0, opaque, a) for a in (0.0, 2.0, 5.0)}
    for a, peak in peaks.items():
        assert abs(peak - (-theta_o - 2 * math.radians(a))) < 0.006, (a, peak)
    shift = peaks[5.0] - peaks[0.0]
    assert shift == pytest.approx(-2 * math.radians(5.0), abs=0.003)


@pytest.mark.parametrize("theta_o", [-0.3, 0.2])
def test_tt_lobe_is_shifted_the_other_way(theta_o):
    """Clear fibre, light behind it (azimuth pi, where only TT peaks at h = 0): theta_i = -theta_o + alpha."""
    peaks = {a: _scan(theta_o, math.pi, np.zeros(3), a, beta_n=0.1) for a in (0.0, 5.0)}
    for a, peak in peaks.items():
        assert abs(peak - (-theta_o + math.radians(a))) < 0.006, (a, peak)


# (e) absorption from colour and melanin ---------------------------------------------------------------------------


def test_published_absorption_values():
    np.testing.assert_array_equal(hair.EUMELANIN_SIGMA_A, [0.419, 0.697, 1.37])
    np.testing.assert_array_equal(hair.PHEOMELANIN_SIGMA_A, [0.187, 0.4, 1.05])
    np.testing.assert_allclose(hair.sigma_a_from_melanin(1.3, 0.2), [0.5821, 0.9861, 1.991])  # Mitsuba's default
    np.testing.assert_allclose(hair.sigma_a_from_melanin(0.0, 1.0), hair.PHEOMELANIN_SIGMA_A)
    bn = 0.3  # Chiang et al. eq. (4), as pbrt-v3 SigmaAFromReflectance
    d = 5.969 - 0.215 * bn + 2.532 * bn**2 - 10.73 * bn**3 + 5.574 * bn**4 + 0.245 * bn**5
    np.testing.assert_allclose(hair.sigma_a_from_color([0.5, 0.25, 1.0], bn),
                               [(math.log(0.5) / d) ** 2, (math.log(0.25) / d) ** 2, 0.0])
    # longitudinal variances and logistic scale (pbrt-v3 HairBSDF::HairBSDF)
    np.testing.assert_allclose(hair.longitudinal_variances(0.5),
                               (0.726 * 0.5 + 0.812 * 0.25 + 3.7 * 0.5**20) ** 2 * np.array([1, 0.25, 4, 4]))
    assert hair.azimuthal_scale(0.5) == pytest.approx(math.sqrt(math.pi / 8) * (0.265 * 0.5 + 1.194 * 0.25
                                                                                + 5.372 * 0.5**22))


def test_sigma_a_from_color_round_trip():
    """Darker colours absorb more and so scatter less; a fibre's single-scattering albedo exceeds the colour
    asked of the whole (multiply scattering) volume of hair."""
    colors = np.array([[0.9, 0.7, 0.5], [0.6, 0.4, 0.25], [0.3, 0.15, 0.05]])  # light to dark, each red > blue
    for beta_n in (0.3, 0.6):
        sigmas = np.array([hair.sigma_a_from_color(c, beta_n) for c in colors])
        albedos = np.array([hair.albedo(0.0, s, 0.3, beta_n, 2.0, ETA, n_theta=256, n_phi=256) for s in sigmas])
        assert (np.diff(sigmas, axis=0) > 0).all() and (np.diff(sigmas, axis=1) > 0).all()
        assert (np.diff(albedos, axis=0) < 0).all() and (np.diff(albedos, axis=1) < 0).all()
        assert (albedos > colors).all() and (albedos < 1).all()
    np.testing.assert_array_equal(hair.sigma_a_from_color([1, 1, 1], 0.3), 0)


def test_parameters_are_checked():
    with pytest.raises(ValueError):
        hair.longitudinal_variances(0.0)
    with pytest.raises(ValueError):
        hair.azimuthal_scale(1.5)
    with pytest.raises(ValueError):
        hair.fsum([0, 0, 1], [0, 0, 1], [1, 0, 0], 0.0, np.zeros(3), 0.3, 0.3, 2.0, 1.0)
    with pytest.raises(ValueError):
        hair.offsets(0)


# (f) Mitsuba 3's own hair BSDF ------------------------------------------------------------------------------------


def _mitsuba_eval(mi, bsdf, wo, wi, t, h, y_axis):
    """Mitsuba's ``hair`` eval for eye wo, light wi, offset h, with the shading frame's y axis ``y_axis`` (+-t).

    Mitsuba's hair reads the tangent as the local y axis and h as sin of the angle between wo's
    projection and the shading normal (``gamma(si.wi)``), so the normal is wo's projection rotated
    by -asin(h) about t; si.wi is Mitsuba's eye direction, eval's argument the light's.
    """
    u = wo - (wo @ t) * t
    u /= np.linalg.norm(u)
    g = math.asin(h)
    n = math.cos(g) * u - math.sin(g) * np.cross(t, u)
    s = np.cross(y_axis, n)
    si = mi.SurfaceInteraction3f()
    si.sh_frame = mi.Frame3f(mi.Vector3f(s), mi.Vector3f(y_axis), mi.Vector3f(n))
    si.wi = si.to_local(mi.Vector3f(wo))
    return np.array(bsdf.eval(mi.BSDFContext(), si, si.to_local(mi.Vector3f(wi))), np.float64)


def test_matches_mitsuba_hair_bsdf():
    """fsum = Mitsuba 3's ``hair`` eval (which includes the cosine: it returns pbrt's f |cos theta_i|).

    Mapping: Mitsuba's local y = -t (Mitsuba, like pbrt-v4, shifts R towards its +y), or equally
    y = +t with ``scale_tilt = -alpha`` (what a root-to-tip ``bsplinecurve`` gives); ``ext_ior = 1``
    (Mitsuba's default exterior is air, 1.000277). The residual (~0.5 % at most) is Mitsuba's
    float32 and its truncated Bessel I0 (an 11-term series below 10 / kappa > 10, a two-term
    asymptotic above 12).
    """
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    rng = np.random.default_rng(3)
    errors = []
    for k in range(48):
        eu, pheo = rng.uniform(0.0, 2.0, 2)
        beta_m, beta_n = rng.uniform(0.15, 0.9, 2)
        alpha = rng.uniform(0.0, 5.0)
        t, wo, wi = _units(rng, 3)
        h = rng.uniform(-0.95, 0.95)
        flipped = k % 2 == 0
        bsdf = mi.load_dict({"type": "hair", "eumelanin": eu, "pheomelanin": pheo, "longitudinal_roughness": beta_m,
                             "azimuthal_roughness": beta_n, "scale_tilt": alpha if flipped else -alpha,
                             "int_ior": ETA, "ext_ior": 1.0})
        m = _mitsuba_eval(mi, bsdf, wo, wi, t, h, -t if flipped else t)
        f = hair.fsum(wo, wi, t, h, hair.sigma_a_from_melanin(eu, pheo), beta_m, beta_n, alpha, ETA)
        np.testing.assert_allclose(m, f, rtol=0.01, atol=1e-6)
        errors.append(np.max(np.abs(m - f) / np.maximum(f, 1e-6)))
    assert np.median(errors) < 1e-3


def test_back_scattering_is_zinkes_series():
    """Zinke et al. 2008's local back-scattering A_b = A_1 + A_3 against the series it sums: light
    back-scattered once after 2k forward scatterings there and back (A_1 = a_b sum_k>=1 a_f^2k), and
    three times (A_3 = a_b^3 a_f^2 sum_k C(k + 2, 2) a_f^2k); no absorption, no series (0)."""
    from math import comb

    rng = np.random.default_rng(0)
    a_f, a_b = rng.uniform(0.0, 0.9, 50), rng.uniform(0.0, 0.1, 50)
    k = np.arange(400)[:, None]
    a1 = a_b * (a_f ** (2 * (k + 1))).sum(0)
    a3 = a_b**3 * a_f**2 * (np.array([comb(int(j) + 2, 2) for j in k[:, 0]])[:, None] * a_f ** (2 * k)).sum(0)
    np.testing.assert_allclose(hair.back_scattering(a_f, a_b), a1 + a3, rtol=1e-10)
    assert hair.back_scattering(1.0, 0.3) == 0.0
