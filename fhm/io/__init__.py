"""File input/output: native USD storage (the only package that imports ``pxr``).

>>> import fhm
>>> fhm.io.save(groom, "groom.usdc")        # doctest: +SKIP
>>> obj = fhm.io.load("groom.usdc")         # Groom or Strands  # doctest: +SKIP
"""

from .usd import load, new_stage, open_stage, read_stage, save, write_stage

__all__ = ["load", "save", "read_stage", "write_stage", "open_stage", "new_stage"]
