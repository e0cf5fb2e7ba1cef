"""facegeo: Riemannian shape analysis of 3D facial surfaces.

Implements Samir, Srivastava, Daoudi and Klassen, "An Intrinsic Framework for
Analysis of Facial Surfaces" (IJCV 2009): a face is an indexed collection of
closed level curves of the surface distance from the nose tip, compared on the
space of closed curves by path-straightening geodesics.

The subpackages, from the bottom layer up (a module imports only from its own layer or
below; ``tests/test_layering.py`` checks it):

- `facegeo.core`: errors, tolerances, atomic writes, progress
- `facegeo.geometry`: the curve space C, the face space H, Karcher means, the elastic metric
  and radial faces (pure numpy)
- `facegeo.mesh`: meshes, topology, pre-processing, landmarks, surface distances
- `facegeo.io`: mesh formats and the stores
- `facegeo.curves`, `facegeo.data`, `facegeo.eval`: scan to face; data sets; recognition,
  the ICP baseline and metric fitting
- `facegeo.workflow`, `facegeo.viz`, `facegeo.cli`: what the workflow runs; figures and
  the report; the command line

The most used names are re-exported here and imported on first use, so that
``import facegeo`` stays cheap.
"""

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_EXPORTS = {
    "FacegeoError": "facegeo.core.errors",
    "Mesh": "facegeo.mesh.base",
    "read_mesh": "facegeo.io.meshes",
    "write_mesh": "facegeo.io.meshes",
    "Face": "facegeo.geometry.face",
    "read_face": "facegeo.io.store",
    "write_face": "facegeo.io.store",
    "CurveOptions": "facegeo.curves.pipeline",
    "scan_to_face": "facegeo.curves.pipeline",
    "process_scan": "facegeo.curves.pipeline",
    "FaceMetric": "facegeo.geometry.face_space",
    "distance": "facegeo.geometry.face_space",
    "geodesic": "facegeo.geometry.face_space",
    "pairwise_distances": "facegeo.geometry.face_space",
    "karcher_mean": "facegeo.geometry.karcher",
    "RadialFace": "facegeo.geometry.radial_face",
    "RadialMetric": "facegeo.geometry.radial_face",
    "radial_distance": "facegeo.geometry.radial_face",
    "radial_distance_block": "facegeo.geometry.radial_face",
    "radial_karcher_mean": "facegeo.geometry.radial_face",
    "read_radial_face": "facegeo.io.store",
    "write_radial_face": "facegeo.io.store",
    "radial_face_from_canonical": "facegeo.curves.radial",
    "fit_metric": "facegeo.eval.metric_learning",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'facegeo' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
