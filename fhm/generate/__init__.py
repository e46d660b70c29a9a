"""Hair generation: presets (the paper's head, Fig. 1), guide styling and branch expansion.

- :func:`paper` - the paper's ellipsoid head: 1722 bundles, 76,619 hairs (Fig. 3-6);
- :func:`fig1` and :func:`fig1_options` - the single bundle of Fig. 1 (a)-(f);
- :func:`mesh_groom` - the paper's groom on a mesh head (:func:`fhm.model.load_head`): roots as blue
  noise on the mesh's scalp (:mod:`fhm.generate.mesh_scalp`), draped with the head's signed distance
  field (:func:`signed_distance_field`, :mod:`fhm.generate.sdf`);
- :func:`expand` - bundles -> explicit hairs (:class:`fhm.model.Strands`), in object or screen
  space (PAPER.md §2.3); :func:`expand_points` is its array core and :func:`expand_numpy` the
  pure-NumPy reference (slow path).

The meaning of thickness, randomness and the truncation bound is documented in
:mod:`fhm.generate.expansion`.
"""

from .expansion import TRUNCATED_STD, TRUNCATION, Expander, expand, expand_numpy, expand_points, hair_offsets
from .mesh_groom import mesh_groom
from .mesh_scalp import sample_mesh_roots
from .presets import (
    FIG1_RANDOMNESS,
    FIG1_THICKNESS,
    FIG1_VARIANTS,
    FIG6_RANDOMNESS_SCALE,
    PAPER_BUNDLES,
    PAPER_HAIRS,
    PAPER_HEAD_CENTER,
    PAPER_HEAD_RADII,
    PAPER_RANDOMNESS,
    PAPER_THICKNESS,
    fig1,
    fig1_guide,
    fig1_options,
    paper,
)
from .sdf import SignedDistanceField, signed_distance_field

__all__ = [
    "paper", "fig1", "mesh_groom", "sample_mesh_roots", "signed_distance_field", "SignedDistanceField", "fig1_options", "fig1_guide", "expand", "expand_points", "expand_numpy", "hair_offsets", "Expander",
    "TRUNCATION", "TRUNCATED_STD", "PAPER_BUNDLES", "PAPER_HAIRS", "PAPER_HEAD_RADII", "PAPER_HEAD_CENTER",
    "PAPER_THICKNESS", "PAPER_RANDOMNESS", "FIG6_RANDOMNESS_SCALE", "FIG1_VARIANTS", "FIG1_THICKNESS",
    "FIG1_RANDOMNESS",
]
