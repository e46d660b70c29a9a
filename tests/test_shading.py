"""The shading seam (fhm.render.shading): models produce per-fragment channels, the compositor
accumulates them; the paper's scalar path is the fast special case of the general RGB one."""

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

import fhm
from fhm.camera import Camera
from fhm.errors import ValidationError
from fhm.render import BundleColorShading, Shading, ShadingModel, render
from fhm.render.shading import MODELS, Segments, model


@pytest.fixture(scope="module")
def groom():
    return fhm.generate.paper(bundles=300, hairs=6000)


@pytest.fixture(scope="module")
def plain(groom):
    """The same groom without its per-bundle colours (the paper preset has some)."""
    return fhm.Groom(**_fields(groom))


CAM = Camera.paper(96, 96)


@pytest.mark.parametrize("aa", [True, False])
@pytest.mark.parametrize("space", ["screen", "object"])
def test_rgb_path_draws_the_scalar_paper_image(plain, aa, space):
    """BundleColorShading without a groom colour is the paper's model through three channels."""
    assert plain.color is None
    scalar = render(plain, camera=CAM, aa=aa, space=space)
    rgb = render(plain, camera=CAM, aa=aa, space=space, shading=BundleColorShading())
    assert np.abs(scalar[..., 3] - rgb[..., 3]).max() == 0.0  # coverage does not depend on colour
    np.testing.assert_allclose(rgb, scalar, atol=2e-6)
    assert np.ptp(scalar[..., :3]) > 0.1  # not an empty image


def test_a_groom_colour_is_the_scalar_image_of_that_hair_colour():
    one = fhm.generate.fig1("f")
    red = fhm.Groom(**{**_fields(one), "color": np.float32([[0.9, 0.1, 0.05]])})
    cam = Camera.fig1(64, 64)
    want = render(one, camera=cam, shading=Shading(hair_color=(0.9, 0.1, 0.05)))
    got = render(red, camera=cam, shading="bundle-color")
    np.testing.assert_allclose(got, want, atol=2e-6)
    assert not np.allclose(got, render(one, camera=cam), atol=1e-3)  # the colour shows


def test_the_paper_presets_bundle_colours_show_only_under_bundle_color(groom, plain):
    assert groom.color is not None
    np.testing.assert_array_equal(render(groom, camera=CAM), render(plain, camera=CAM))  # the paper ignores it
    assert np.abs(render(groom, camera=CAM, shading="bundle-color") - render(plain, camera=CAM)).max() > 1e-3


def _fields(groom):
    return {k: getattr(groom, k) for k in ("guides", "branch_count", "thickness", "randomness", "scalp_direction",
                                           "seed", "hair_width", "head")}


def test_per_bundle_colours_composite_linearly(groom):
    """With no specular term and no background, premultiplied RGB is linear in the bundles' colours."""
    rng = np.random.default_rng(3)
    ca, cb = rng.random((2, groom.n_bundles, 3)).astype(np.float32)
    flat = BundleColorShading(specular=0.0, background=None)
    img = {k: render(fhm.Groom(**{**_fields(groom), "color": c}), camera=CAM, shading=flat, head=False)
           for k, c in (("a", ca), ("b", cb), ("ab", ca + cb))}
    np.testing.assert_allclose(img["a"][..., :3] + img["b"][..., :3], img["ab"][..., :3], atol=1e-5)
    np.testing.assert_array_equal(img["a"][..., 3], img["ab"][..., 3])


@dataclass(frozen=True)
class Flat(ShadingModel):
    """A model defined outside fhm: one RGB per fragment, nothing else."""

    rgb: tuple = (0.2, 0.4, 0.6)
    channels: ClassVar[int] = 3

    def shade(self, segments: Segments) -> np.ndarray:
        return np.tile(np.float32(self.rgb), (len(segments), 1))

    def basis(self):
        return np.zeros(3), np.eye(3)


def test_a_new_model_needs_no_compositor_change(groom):
    img = render(groom, camera=CAM, shading=Flat(background=None), head=False)
    alpha = img[..., 3]
    assert alpha.max() > 0.99 and (alpha > 0).mean() > 0.2
    np.testing.assert_allclose(img[..., :3], alpha[..., None] * np.float32([0.2, 0.4, 0.6]), atol=1e-5)


def test_a_model_with_the_wrong_channel_count_is_refused(groom):
    @dataclass(frozen=True)
    class Broken(Flat):
        channels: ClassVar[int] = 1

    with pytest.raises(ValidationError, match="channels"):
        render(groom, camera=CAM, shading=Broken())


def test_models_by_name():
    assert isinstance(model(None), Shading) and type(model("paper")) is Shading
    assert isinstance(model("bundle-color"), BundleColorShading)
    assert model(Flat()) == Flat()
    with pytest.raises(ValidationError, match="shading"):
        model("phong")
    from fhm.cli import SHADING_CHOICES

    assert SHADING_CHOICES == tuple(MODELS)


def test_guide_segments_only_are_shaded_under_the_paper_rule(groom):
    """Branches take their guide's channels (§4): a model sees only the guides' segments."""
    seen = []

    @dataclass(frozen=True)
    class Spy(Flat):
        def shade(self, segments):
            seen.append((len(segments), segments.bundle.copy()))
            return super().shade(segments)

    render(groom, camera=CAM, shading=Spy())
    n, bundle = seen[0]
    assert n == groom.n_bundles * (groom.points_per_guide - 1)
    np.testing.assert_array_equal(bundle, np.repeat(np.arange(groom.n_bundles), groom.points_per_guide - 1))
    render(groom, camera=CAM, shading=Spy(shade_branches_by_guide=False))
    assert seen[1][0] == groom.total_hairs * (groom.points_per_guide - 1)
