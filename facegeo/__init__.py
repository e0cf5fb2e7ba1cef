"""facegeo: Riemannian shape analysis of 3D facial surfaces.

Implements Samir, Srivastava, Daoudi and Klassen, "An Intrinsic Framework for
Analysis of Facial Surfaces" (IJCV 2009): a face is an indexed collection of
closed level curves of the surface distance from the nose tip, compared on the
space of closed curves by path-straightening geodesics.
"""

__version__ = "0.1.0"

from facegeo.errors import FacegeoError  # noqa: E402

__all__ = ["FacegeoError", "__version__"]
