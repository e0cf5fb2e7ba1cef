"""Exception types. Every error facegeo raises on bad input is a `FacegeoError`.

Messages name the file (or array, or config key) and the problem, so that a
user can act on them without reading a traceback.
"""

from __future__ import annotations


class FacegeoError(Exception):
    """Base class of all facegeo errors."""


class MeshReadError(FacegeoError):
    """A mesh file cannot be read: missing, empty, truncated, malformed or unsupported."""


class MeshError(FacegeoError):
    """A mesh is unusable: wrong shapes, non-finite coordinates, bad indices, no triangles."""


class ManifestError(FacegeoError):
    """A scan table (manifest) is malformed: columns, ids, paths."""


class ModelFileError(FacegeoError):
    """A morphable-model file is missing arrays or has inconsistent shapes."""


class PreprocessError(FacegeoError):
    """Pre-processing cannot produce a usable facial surface."""


class LandmarkError(FacegeoError):
    """The nose tip or the canonical frame cannot be found."""


class SurfaceDistanceError(FacegeoError):
    """Surface distances cannot be computed (unknown method, bad source, disconnected mesh)."""


class LevelCurveError(FacegeoError):
    """A level set is not a single closed curve around the nose tip.

    Attributes
    ----------
    level : float or None
        The offending level, mm.
    suggested_max_level : float or None
        The largest maximum level `L` for which every level would be a closed loop, mm.
    """

    def __init__(self, message: str, level: float | None = None,
                 suggested_max_level: float | None = None):
        super().__init__(message)
        self.level = level
        self.suggested_max_level = suggested_max_level


class RadialCurveError(FacegeoError):
    """Radial curves cannot be extracted: bad arguments or an unusable mesh (a curve that
    breaks off is not an error: it is marked missing)."""


class StoreError(FacegeoError):
    """A Zarr store is missing, incomplete or has an unexpected layout."""


class GeometryError(FacegeoError):
    """Inputs to the curve or face geometry have wrong shapes or are not on the space."""


class ConfigError(FacegeoError):
    """A configuration value is invalid."""


class RecognitionError(FacegeoError):
    """Inputs to a recognition protocol are inconsistent (shapes, ids, empty gallery)."""


class ScanOrderError(RecognitionError):
    """A distance matrix store lists its scans in another order than the scan table."""


class BaselineError(FacegeoError):
    """The rigid-alignment baseline distance cannot be computed (empty mesh, bad parameters)."""


class RegistrationError(BaselineError):
    """A scan cannot be registered to the baseline's reference surface (too little of the
    reference's face region covered after registration, or too few vertices)."""


class ReportError(FacegeoError):
    """A figure or report cannot be written from the given inputs."""


class TableError(FacegeoError):
    """A table (CSV/TSV) facegeo wrote cannot be read."""


class OutputError(FacegeoError):
    """An output path cannot be written (exists with foreign content, clashes with another)."""


class MetricError(FacegeoError):
    """A metric file that cannot be read or used, or a fit that cannot be made."""


class UnitsError(FacegeoError):
    """A scan's units are unknown, or its extent fits no unit (units auto)."""
