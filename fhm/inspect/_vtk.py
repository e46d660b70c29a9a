"""The one door to PyVista/VTK: picks a headless OpenGL window before VTK makes one.

VTK 9.4+ chooses its OpenGL window at run time and tries X11 first; without a display that
prints "bad X server connection" before falling back to EGL. When no display is present we
ask for EGL up front (``VTK_DEFAULT_OPENGL_WINDOW``), unless the user chose a window already.

VTK's warnings (a degenerate view of a hair file with absurd coordinates: "Resetting view-up since
view plane normal is parallel") are printed by its logger straight to standard error, as coloured
multi-line blocks; fhm shows only VTK's errors (``FHM_DEBUG=1``: everything VTK says).
"""

from __future__ import annotations

import os
import sys


def has_display() -> bool:
    """True when an interactive window can be opened (X11/Wayland on Linux; always on macOS/Windows)."""
    if sys.platform.startswith(("win", "darwin")):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def pyvista():
    """Import and return :mod:`pyvista`, choosing a headless window when there is no display."""
    if not has_display():
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv

    if not os.environ.get("FHM_DEBUG"):
        from vtkmodules.vtkCommonCore import vtkLogger

        vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)
    return pv
