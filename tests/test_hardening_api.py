"""Hardening of the Python API's numeric parameters: extreme values end in one ValidationError
(naming the parameter) before any arithmetic can overflow, never in a NumPy warning, an
OverflowError or NaN output."""

import warnings

import numpy as np
import pytest

import fhm.animate
import fhm.generate
from fhm.animate.dynamics import MAX_ACCELERATION, MAX_FPS, MAX_RANDOMNESS_GAIN, MIN_FPS
from fhm.animate.wind import MAX_WIND
from fhm.errors import ValidationError


@pytest.fixture(scope="module")
def groom():
    return fhm.generate.paper(bundles=12)


REFUSED = [
    (dict(fps=5e-324), "fps"), (dict(fps=1e-300), "fps"), (dict(fps=MIN_FPS / 2), "fps"), (dict(fps=1e308), "fps"),
    (dict(randomness_gain=1e308), "randomness_gain"), (dict(randomness_gain=MAX_RANDOMNESS_GAIN * 1.01), "randomness_gain"),
    (dict(wind=(1e308, 0, 0)), "wind"), (dict(wind=(1e308, 1e308, 1e308)), "wind"), (dict(wind=(9e3, 9e3, 0)), "wind"),
    (dict(gravity=1e300), "gravity"), (dict(gravity=MAX_ACCELERATION * 2), "gravity"),
]


@pytest.mark.parametrize("kwargs, name", REFUSED, ids=[f"{n}={list(k.values())[0]}" for k, n in REFUSED])
def test_simulate_refuses_extremes_with_one_validation_error(groom, kwargs, name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no NumPy overflow warning on the way to the error
        with pytest.raises(ValidationError) as err:
            fhm.animate.simulate(groom, frames=3, **kwargs)
    assert err.value.attribute == name
    assert "\n" not in str(err.value)


ACCEPTED = [dict(fps=MIN_FPS), dict(fps=MAX_FPS), dict(randomness_gain=MAX_RANDOMNESS_GAIN),
            dict(wind=(MAX_WIND, 0, 0)), dict(gravity=MAX_ACCELERATION), dict(damping=1e308),
            dict(fps=MIN_FPS, substeps=1000, wind=(0.99 * MAX_WIND, 0, 0))]


@pytest.mark.parametrize("kwargs", ACCEPTED, ids=[str(k) for k in ACCEPTED])
def test_simulate_at_its_limits_gives_finite_frames(groom, kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        anim = fhm.animate.simulate(groom, frames=3, **kwargs)
    assert np.isfinite(anim.points).all() and np.isfinite(anim.randomness).all()
    # the guides keep their segment lengths (follow-the-leader), however hard they are pushed
    rest = np.linalg.norm(np.diff(groom.guides, axis=1), axis=2)
    moved = np.linalg.norm(np.diff(anim.points[-1], axis=1), axis=2)
    np.testing.assert_allclose(moved, rest, rtol=1e-3, atol=1e-6)


def test_wind_field_caps_its_own_parameters():
    for kwargs in (dict(wavelength=5e-324), dict(gust_speed=5e-324), dict(gust_speed=1e308)):
        with pytest.raises(ValidationError):
            fhm.animate.WindField((1.0, 0.0, 0.0), **kwargs)
