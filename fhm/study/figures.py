"""The paper's figures, each with its caption (in English) and the command that makes it.

Used by ``fhm reproduce``; every entry of :data:`FIGURES` can also be made alone with
:func:`make`. Each figure is rendered at 512 x 512 (the size of Fig. 5) and written as PNG.

A figure's printed command writes exactly the PNG :func:`make` writes (tests/test_figure_commands.py
runs them all): a maker draws through the function ``fhm render`` draws through,
:meth:`fhm.render.RenderOptions.image`, with the options the command's flags give (its ``fhm render``
flags are written from those options, :func:`render_flags`), and makes its groom, expansion and
animation with the arguments the command's ``fhm groom``, ``fhm expand`` and ``fhm animate`` pass.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from functools import lru_cache
from pathlib import Path

from ..animate.randomness import FIG9_RANDOMNESS_GAIN as FIG9_GAIN
from ..generate.presets import FIG6_RANDOMNESS_SCALE as FIG6_SCALE
from ..generate.presets import fig1_options
from ..render.options import RenderOptions

SIZE = 512


@dataclass(frozen=True)
class Figure:
    """One figure: ``name`` (file stem), the paper's caption, fhm's note, the CLI command, a maker.

    ``options``: the :class:`~fhm.render.RenderOptions` its maker draws with, which the command's
    last ``fhm render`` gives.
    """

    name: str
    caption: str
    note: str
    command: str
    render: Callable[[], object]
    options: RenderOptions | None = None


def _options(**changes) -> RenderOptions:
    return RenderOptions(size=SIZE, **changes)


def render_flags(options: RenderOptions) -> str:
    """The ``fhm render`` flags that give ``options`` (``" --space object --camera three-quarter"``):
    one for each field that differs from the command's defaults (which are RenderOptions' own).

    >>> render_flags(RenderOptions(guides_only=True, aa=False))
    ' --guides-only --no-aa'
    >>> render_flags(RenderOptions(shading="diagram", translate_axis=(1, 0, 0)))
    ' --shading diagram --translate-axis 1,0,0'
    """
    default = RenderOptions()
    flags = []
    for name, flag in (("size", "--size"), ("space", "--space"), ("camera", "--camera"), ("guides_only", "--guides-only"),
                       ("aa", "--no-aa"), ("shading", "--shading"), ("line_width", "--line-width"),
                       ("translate_axis", "--translate-axis"), ("composite", "--composite")):
        value = getattr(options, name)
        if value == getattr(default, name):
            continue
        if isinstance(value, bool):
            flags.append(flag)
        elif isinstance(value, tuple):
            flags.append(f"{flag} {','.join(f'{v:g}' for v in value)}")
        else:
            flags.append(f"{flag} {value:g}" if isinstance(value, float) else f"{flag} {value}")
    shown = {"size", "space", "camera", "guides_only", "aa", "shading", "line_width", "translate_axis", "composite"}
    other = [f.name for f in fields(options) if f.name not in shown and getattr(options, f.name) != getattr(default, f.name)]
    if other:
        raise ValueError(f"no fhm render flag is written here for {other}")
    return "".join(f" {f}" for f in flags)


@lru_cache(maxsize=4)
def _paper(randomness_scale: float = 1.0):
    """``fhm groom --preset paper [--randomness-scale S]``'s groom."""
    from .. import generate

    return generate.paper(seed=0, randomness_scale=randomness_scale)


def _fig1(variant: str, options: RenderOptions):
    def make():
        from .. import generate

        return options.image(generate.fig1(variant, seed=0))  # fhm groom --preset fig1 --variant V
    return make


def _head(options: RenderOptions, *, randomness_scale: float = 1.0, expand_space: str | None = None):
    """A paper-head figure; ``expand_space``: the groom first goes through ``fhm expand --space``
    (its default camera), and the strands file is rendered."""
    def make():
        groom = _paper(randomness_scale)
        if expand_space is not None:
            from .. import generate

            camera = RenderOptions().camera_for(groom) if expand_space == "screen" else None  # as fhm expand
            return options.image(generate.expand(groom, space=expand_space, camera=camera))
        return options.image(groom)
    return make


ANIMATION_FRAMES = 21
"""``fhm animate --frames``'s default: frames 0 (the rest pose) to 20."""


@lru_cache(maxsize=3)
def _wind(randomness_gain: float, wind_model: str = "gusty"):
    """``fhm animate paper.usdc -o OUT [--randomness-gain K] [--wind-model M]``'s animation."""
    from .. import animate

    return animate.simulate(_paper(), frames=ANIMATION_FRAMES, wind=None, randomness_gain=randomness_gain, fps=24.0,
                            start_frame=0.0, wind_model=wind_model, volume=animate.DEFAULT_VOLUME)


def _windy(frame: int, options: RenderOptions, *, gain: float = 0.0, wind_model: str = "gusty"):
    def make():
        return options.image(_wind(gain, wind_model), frame)
    return make


_FIG1_CAPTIONS = {
    "a": "(a) A reference hair (guide): a polyline of 20 points.",
    "b": "(b) 10 branch hairs generated by rotation.",
    "c": "(c) 10 branch hairs generated by horizontal translation.",
    "d": "(d) 10 branch hairs generated by vertical translation.",
    "e": "(e) 10 branch hairs generated by rotation and translation.",
    "f": "(f) 100 branch hairs generated by rotation and translation.",
}


def _figure(name: str, caption: str, note: str, options: RenderOptions, maker, render_input: str, *,
            before: str = "", frame: int | None = None) -> Figure:
    """A figure whose command is ``before && fhm render render_input -o name.png [--frame F] FLAGS``,
    the flags written from the ``options`` its maker ``maker(options)`` draws with."""
    at = "" if frame is None else f" --frame {frame}"
    command = f"{before + ' && ' if before else ''}fhm render {render_input} -o {name}.png{at}{render_flags(options)}"
    return Figure(name, caption, note, command, maker(options), options)


DIAGRAM = _options(shading="diagram")
"""Fig. 1's look: ``--shading diagram`` (:class:`fhm.render.DiagramShading`)."""

FIGURES: tuple[Figure, ...] = (
    *(_figure(f"fig1{v}", f"Fig. 1 {cap}", "One bundle, branches generated in screen space (the paper's method), "
              f"drawn as a diagram (--shading diagram): lines {DIAGRAM.shading_model().line_width:g} pixels wide "
              "(--line-width; the real 80 um hair would be 0.07 px here), near-black on white.",
              DIAGRAM.with_(**fig1_options(v)), lambda o, v=v: _fig1(v, o), f"fig1{v}.usda",
              before=f"fhm groom --preset fig1 --variant {v} -o fig1{v}.usda")
      for v, cap in _FIG1_CAPTIONS.items()),
    _figure("fig3", "Fig. 3: 1722 guide hairs on an ellipsoid head, shaded, without anti-aliasing.",
            "Guides only, aliased 1-pixel lines.", _options(guides_only=True, aa=False), _head, "paper.usdc",
            before="fhm groom --preset paper -o paper.usdc"),
    _figure("fig4", "Fig. 4: the guides of Fig. 3 with anti-aliasing; less aliasing, but guides alone look thin.",
            "Guides only, analytic area coverage.", _options(guides_only=True), _head, "paper.usdc"),
    _figure("fig5", "Fig. 5: guides and branch hairs, 76,619 hairs from the same 1722 guides (44 per bundle on "
            "average), 512 x 512, anti-aliased; the glossy 'angel ring' appears.",
            "Branches generated in screen space for this view, as the paper does.", _options(), _head, "paper.usdc"),
    _figure("fig5-object", "Fig. 5, object-space branches (fhm's view-independent variant) for comparison.",
            "Branches generated in 3-D around each guide; this is what fhm exports.", _options(space="object"),
            _head, "paper.usdc"),
    _figure("fig5-screen-side", "The screen-space branches of Fig. 5 (made for the frontal view) seen from the side.",
            "Screen-space branches are made in the paper camera's image plane and keep their guide's depth, so "
            "each bundle is a fan parallel to that plane; seen from elsewhere its spread is foreshortened. At "
            "the paper's bundle size (2 mm thickness, 0.02 rad randomness) the difference from the object-space "
            "view below is small; it grows with thickness and randomness.",
            _options(camera="three-quarter"), lambda o: _head(o, expand_space="screen"), "paper-screen.usdc",
            before="fhm expand paper.usdc -o paper-screen.usdc --space screen"),
    _figure("fig5-object-side", "The object-space branches seen from the same side view.",
            "Object-space branches look the same from every view.", _options(space="object", camera="three-quarter"),
            _head, "paper.usdc"),
    _figure("fig6", "Fig. 6: as Fig. 5 with a large bundle randomness, all other attributes equal.",
            f"Randomness x {FIG6_SCALE:g} (fhm.generate.FIG6_RANDOMNESS_SCALE).", _options(),
            lambda o: _head(o, randomness_scale=FIG6_SCALE), "fig6.usdc",
            before=f"fhm groom --preset paper --randomness-scale {FIG6_SCALE:g} -o fig6.usdc"),
    _figure("fig6-object", "Fig. 6 with object-space branches.", f"Randomness x {FIG6_SCALE:g}, object space.",
            _options(space="object"), lambda o: _head(o, randomness_scale=FIG6_SCALE), "fig6.usdc"),
    *(_figure(f"fig7-{f}", f"Fig. 7 (frame {f}): guides only, deformed by wind from the left of the screen "
              "(no anti-aliasing).",
              "Real dynamics (fhm.animate: position-based, roots pinned, inextensible, bending, head collision "
              "along whole segments, a volume term keeping bundles apart), fhm's gusty wind (--wind-model gusty, "
              "the default; the paper's constant wind is the next figure), 24 fps, frame 0 is the rest pose.",
              _options(guides_only=True, aa=False), lambda o, f=f: _windy(f, o), "wind.usdc", frame=f,
              before="fhm animate paper.usdc -o wind.usdc") for f in (10, 20)),
    *(_figure(f"fig7-constant-{f}", f"Fig. 7 (frame {f}) as the paper has it: a wind of constant direction and "
              "strength (no anti-aliasing).",
              "The same dynamics under the paper's wind (--wind-model constant: no gusts, the same strength over "
              "the whole head); fhm's figures 7-9 above use its gusty wind.",
              _options(guides_only=True, aa=False), lambda o, f=f: _windy(f, o, wind_model="constant"),
              "wind-constant.usdc", frame=f,
              before="fhm animate paper.usdc -o wind-constant.usdc --wind-model constant") for f in (10, 20)),
    *(_figure(f"fig8-{f}", f"Fig. 8 (frame {f}): branch hairs generated from the guides of Fig. 7, attributes as "
              "in Fig. 5 (anti-aliased).", "Constant randomness (gain K = 0).", _options(),
              lambda o, f=f: _windy(f, o), "wind.usdc", frame=f) for f in (10, 20)),
    *(_figure(f"fig9-{f}", f"Fig. 9 (frame {f}): as Fig. 8, with bundle randomness growing with the guide's "
              "deformation (anti-aliased).",
              f"r = r_rest (1 + K d), d = mean displacement from rest / guide length, K = {FIG9_GAIN:g} "
              "(fhm.animate.FIG9_RANDOMNESS_GAIN).", _options(), lambda o, f=f: _windy(f, o, gain=FIG9_GAIN),
              "wind-k20.usdc", frame=f,
              before=f"fhm animate paper.usdc -o wind-k20.usdc --randomness-gain {FIG9_GAIN:g}") for f in (10, 20)),
)


def make(figure: Figure, out_dir: str | Path) -> Path:
    """Render ``figure`` to ``out_dir/<name>.png`` and return the path."""
    from ..render import write_image

    path = Path(out_dir) / f"{figure.name}.png"
    write_image(figure.render(), path)
    return path
