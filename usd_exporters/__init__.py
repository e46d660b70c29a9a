"""Pipeline-ready USD for Blender, Houdini, Unreal and usdview, built on fhm's public API.

Not built yet (issue #7): :func:`export` and :func:`check` raise
:class:`fhm.errors.NotImplementedYet` so that callers get a clear message instead of a file
that a DCC would misread.
"""

from fhm.errors import NotImplementedYet

TARGETS = ("generic", "blender", "houdini", "unreal")


def export(obj, path, target: str = "generic"):
    """Write ``obj`` as pipeline USD for ``target`` (not built yet, issue #7)."""
    raise NotImplementedYet("usd_exporters.export is not built yet (issue #7)")


def check(path, target: str = "generic"):
    """Lint a pipeline USD file for ``target`` (not built yet, issue #7)."""
    raise NotImplementedYet("usd_exporters.check is not built yet (issue #7)")
