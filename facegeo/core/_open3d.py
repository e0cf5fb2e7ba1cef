"""Import open3d once, reliably.

open3d 0.20 links against ``libusb-1.0.so.0``, which minimal systems lack. The
PyPI package ``libusb-package`` ships that library; loading it into the global
symbol namespace before open3d is imported makes the import succeed without
root. Everything in facegeo that needs open3d calls :func:`open3d`.

open3d runs single-threaded here: its multi-threaded reductions (ICP in the symmetry-plane
fit and the baseline) vary in the last bits from run to run, and facegeo promises that the
same inputs give the same bytes. Parallelism comes from running scans and blocks as separate
jobs instead.

open3d's package imports its plotly viewer (`open3d.visualization.draw_plotly`), which imports
dash: a third of open3d's import time (0.7 of 2.1 s), paid by every job that touches a mesh.
facegeo draws nothing with it, so that one module is a stand-in during the import: its
functions say how to get the real one (``import open3d.visualization.draw_plotly``, which
then loads it).
"""

from __future__ import annotations

import ctypes
import functools
import os
import sys
import types


@functools.lru_cache(maxsize=1)
def open3d():
    """Return the imported ``open3d`` module, preloading libusb if needed."""
    try:
        import libusb_package

        path = libusb_package.get_library_path()
        if path is not None and os.path.exists(str(path)):
            ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
    except (ImportError, OSError):  # pragma: no cover - the system library may suffice
        pass
    viewer = "open3d.visualization.draw_plotly"
    stand_in = viewer not in sys.modules and "open3d" not in sys.modules
    if stand_in:
        sys.modules[viewer] = _ViewerStandIn(viewer)
    try:
        import open3d as o3d
    finally:
        if stand_in and isinstance(sys.modules.get(viewer), _ViewerStandIn):
            del sys.modules[viewer]  # an explicit import of it loads the real module

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    o3d.utility.set_max_threads(1)
    return o3d


class _ViewerStandIn(types.ModuleType):
    """Stands in for open3d's plotly viewer during the import: every name is a function
    that says how to load the real one."""

    def __getattr__(self, name: str):
        if name.startswith("__"):
            raise AttributeError(name)

        def unavailable(*args, **kwargs):
            raise RuntimeError(f"open3d.visualization.{name}: facegeo imports open3d without "
                               f"its plotly viewer; `import {self.__name__}` loads it")

        return unavailable
