"""Faces sampled from a morphable model (the ICT-FaceKit face-region format).

A model file is a numpy ``.npz`` archive (no pickles) with

==================  =======================  =============================================
array               shape                    meaning
==================  =======================  =============================================
neutral             (n, 3) float             the generic neutral face, mm
triangles           (m, 3) int               triangles of the face region
identity_modes      (k, n, 3) float          identity offsets from ``neutral``
expression_modes    (e, n, 3) float          blendshape offsets from ``neutral``
expression_names    (e,) str                 blendshape names (ARKit style)
nose_tip_index      () int                   the nose-tip vertex
landmarks           (l,) int, optional       landmark vertex indices
units               () str, optional         must be ``mm`` when present
==================  =======================  =============================================

A person is ``neutral + sum_k w_k identity_modes[k]`` with ``w_k ~ N(0, 1)`` (optionally
only the first ``n_modes`` modes); an expression adds ``sum_j a_j expression_modes[j]``
with the documented weights `EXPRESSION_BLENDSHAPES` (times a per-scan intensity drawn
from `INTENSITY_RANGE`):

========  ========================================================================
neutral   nothing
smile     mouthSmile_L/R 1, cheekSquint_L/R 0.5
frown     mouthFrown_L/R 1, browDown_L/R 0.5, mouthShrugLower 0.3
angry     browDown_L/R 1, noseSneer_L/R 0.6, mouthPress_L/R 0.7, eyeSquint_L/R 0.3
squint    eyeSquint_L/R 1, eyeBlink_L/R 0.3, cheekSquint_L/R 0.5
scared    browInnerUp_L/R 1, browOuterUp_L/R 0.6, eyeWide_L/R 1, jawOpen 0.3,
          mouthStretch_L/R 0.6
========  ========================================================================

and the strong expressions `STRONG_EXPRESSIONS` (lips apart, the mouth's inside open to the
scanner; not in the default set):

========  ========================================================================
open      jawOpen 1 (the mouth wide open)
surprise  jawOpen 0.7, browInnerUp_L/R 1, browOuterUp_L/R 1, eyeWide_L/R 1,
          mouthFunnel 0.3
shout     jawOpen 0.9, mouthStretch_L/R 0.8, mouthUpperUp_L/R 0.6,
          mouthLowerDown_L/R 1, browDown_L/R 0.8, noseSneer_L/R 0.5
puff      cheekPuff_L/R 1, mouthPucker 0.3
========  ========================================================================

The mesh keeps the model's triangles (for ICT-FaceKit: open eyes and mouth); the scanner
effects of `facegeo.data.scanner` (kind mesh) or the range scanner of
`facegeo.data.range_scanner` (kind range: one viewpoint, a grid of rays, a neck; the
model's Multi-PIE landmarks place its eye regions and occluders) are applied on top. The true nose tip is vertex
``nose_tip_index`` of the noiseless face.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from facegeo.core.errors import ConfigError, ModelFileError
from facegeo.mesh.base import Mesh
from facegeo.data.range_scanner import RangeScannerSettings, scan_with
from facegeo.data.scanner import GeneratedScan, ScannerSettings, ScanResult, write_scans
from facegeo.data.synthetic import scan_rng, subject_ids

#: name -> {blendshape: weight}; see the module docstring.
EXPRESSION_BLENDSHAPES: dict[str, dict[str, float]] = {
    "neutral": {},
    "smile": {"mouthSmile_L": 1.0, "mouthSmile_R": 1.0,
              "cheekSquint_L": 0.5, "cheekSquint_R": 0.5},
    "frown": {"mouthFrown_L": 1.0, "mouthFrown_R": 1.0, "browDown_L": 0.5, "browDown_R": 0.5,
              "mouthShrugLower": 0.3},
    "angry": {"browDown_L": 1.0, "browDown_R": 1.0, "noseSneer_L": 0.6, "noseSneer_R": 0.6,
              "mouthPress_L": 0.7, "mouthPress_R": 0.7, "eyeSquint_L": 0.3, "eyeSquint_R": 0.3},
    "squint": {"eyeSquint_L": 1.0, "eyeSquint_R": 1.0, "eyeBlink_L": 0.3, "eyeBlink_R": 0.3,
               "cheekSquint_L": 0.5, "cheekSquint_R": 0.5},
    "scared": {"browInnerUp_L": 1.0, "browInnerUp_R": 1.0, "browOuterUp_L": 0.6,
               "browOuterUp_R": 0.6, "eyeWide_L": 1.0, "eyeWide_R": 1.0, "jawOpen": 0.3,
               "mouthStretch_L": 0.6, "mouthStretch_R": 0.6},
    "open": {"jawOpen": 1.0},
    "surprise": {"jawOpen": 0.7, "browInnerUp_L": 1.0, "browInnerUp_R": 1.0,
                 "browOuterUp_L": 1.0, "browOuterUp_R": 1.0, "eyeWide_L": 1.0,
                 "eyeWide_R": 1.0, "mouthFunnel": 0.3},
    "shout": {"jawOpen": 0.9, "mouthStretch_L": 0.8, "mouthStretch_R": 0.8,
              "mouthUpperUp_L": 0.6, "mouthUpperUp_R": 0.6, "mouthLowerDown_L": 1.0,
              "mouthLowerDown_R": 1.0, "browDown_L": 0.8, "browDown_R": 0.8,
              "noseSneer_L": 0.5, "noseSneer_R": 0.5},
    "puff": {"cheekPuff_L": 1.0, "cheekPuff_R": 1.0, "mouthPucker": 0.3},
}

#: The default expressions, in a fixed order (their index seeds the scans).
EXPRESSIONS = ("neutral", "smile", "frown", "angry", "squint", "scared")

#: Strong expressions (lips apart), after the default ones in the seeding order.
STRONG_EXPRESSIONS = ("open", "surprise", "shout", "puff")

#: Every expression, in the order whose index seeds the scans (the default ones first, so
#: that their scans do not depend on the strong ones).
ALL_EXPRESSIONS = EXPRESSIONS + STRONG_EXPRESSIONS
assert ALL_EXPRESSIONS == tuple(EXPRESSION_BLENDSHAPES)

#: Range of the per-scan expression intensity (the weights above are multiplied by it).
INTENSITY_RANGE = (0.8, 1.0)

_SEED_TAG = 0x3D33


@dataclass(frozen=True)
class MorphableModel:
    """A linear face model.

    Attributes
    ----------
    neutral : (n, 3) float64, mm
    triangles : (m, 3) int32
    identity_modes : (k, n, 3) float32, mm
    expression_modes : (e, n, 3) float32, mm
    expression_names : tuple of str, length e
    nose_tip_index : int
    landmarks : (l,) int64 or None
    path : str
        The file it came from.
    """

    neutral: np.ndarray
    triangles: np.ndarray
    identity_modes: np.ndarray
    expression_modes: np.ndarray
    expression_names: tuple[str, ...]
    nose_tip_index: int
    landmarks: np.ndarray | None
    path: str

    @property
    def n_vertices(self) -> int:
        return len(self.neutral)

    @property
    def n_identity_modes(self) -> int:
        return len(self.identity_modes)


def _array(data, name: str, path: str, required: bool = True):
    if name not in data.files:
        if required:
            raise ModelFileError(f"{path}: array {name!r} is missing "
                                 f"(found: {', '.join(sorted(data.files)) or 'none'})")
        return None
    try:
        return data[name]
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise ModelFileError(f"{path}: array {name!r} cannot be read: {exc}") from None


def load_model(path: str | Path) -> MorphableModel:
    """Read and validate a morphable-model ``.npz`` file.

    Raises
    ------
    ModelFileError
        The file is missing or not an ``.npz`` archive, an array is missing, has the wrong
        shape or type, non-finite values, or indices out of range. The message names the
        file and the array.
    """
    path = Path(path)
    p = str(path)
    if not path.is_file():
        raise ModelFileError(f"{p}: model file not found")
    try:
        data = np.load(path, allow_pickle=False)
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise ModelFileError(f"{p}: not a readable .npz model file ({exc})") from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise ModelFileError(f"{p}: not an .npz archive (a single array was found)")
    with data:
        neutral = _array(data, "neutral", p)
        triangles = _array(data, "triangles", p)
        idm = _array(data, "identity_modes", p)
        exm = _array(data, "expression_modes", p)
        names = _array(data, "expression_names", p)
        tip = _array(data, "nose_tip_index", p)
        landmarks = _array(data, "landmarks", p, required=False)
        units = _array(data, "units", p, required=False)

    def bad(name, problem):
        return ModelFileError(f"{p}: array {name!r} {problem}")

    def check_float(name, a, ndim):
        if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
            raise bad(name, f"must be numeric, got dtype {a.dtype}")
        if a.ndim != ndim or a.shape[-1] != 3:
            raise bad(name, f"must have shape {'(n, 3)' if ndim == 2 else '(k, n, 3)'}, "
                            f"got {a.shape}")
        if not np.isfinite(a).all():
            raise bad(name, "has non-finite values")

    check_float("neutral", neutral, 2)
    n = len(neutral)
    if n < 3:
        raise bad("neutral", f"has only {n} vertices")
    if (not np.issubdtype(triangles.dtype, np.integer) or triangles.ndim != 2
            or triangles.shape[1] != 3 or len(triangles) == 0):
        raise bad("triangles", f"must be a non-empty (m, 3) integer array, got {triangles.shape} "
                               f"{triangles.dtype}")
    if triangles.min() < 0 or triangles.max() >= n:
        raise bad("triangles", f"indexes vertex {int(triangles.max()) if triangles.max() >= n else int(triangles.min())}"
                               f" outside [0, {n - 1}]")
    for name, a in (("identity_modes", idm), ("expression_modes", exm)):
        check_float(name, a, 3)
        if a.shape[1] != n:
            raise bad(name, f"has {a.shape[1]} vertices per mode, 'neutral' has {n}")
    if len(idm) == 0:
        raise bad("identity_modes", "has no modes")
    if names.ndim != 1 or not np.issubdtype(names.dtype, np.str_):
        raise bad("expression_names", f"must be a 1-d string array, got {names.shape} {names.dtype}")
    if len(names) != len(exm):
        raise bad("expression_names", f"has {len(names)} names for {len(exm)} expression modes")
    if len(set(names.tolist())) != len(names):
        raise bad("expression_names", "has repeated names")
    if tip.shape != () or not np.issubdtype(tip.dtype, np.integer):
        raise bad("nose_tip_index", f"must be an integer scalar, got {tip.shape} {tip.dtype}")
    if not 0 <= int(tip) < n:
        raise bad("nose_tip_index", f"is {int(tip)}, outside [0, {n - 1}]")
    if landmarks is not None:
        if (not np.issubdtype(landmarks.dtype, np.integer) or landmarks.ndim != 1
                or (len(landmarks) and (landmarks.min() < 0 or landmarks.max() >= n))):
            raise bad("landmarks", f"must be a 1-d integer array of vertex indices in [0, {n - 1}]")
        landmarks = landmarks.astype(np.int64)
    if units is not None and str(units) != "mm":
        raise bad("units", f"is {str(units)!r}; only 'mm' is supported")
    return MorphableModel(
        neutral=neutral.astype(np.float64), triangles=triangles.astype(np.int32),
        identity_modes=idm.astype(np.float32, copy=False),
        expression_modes=exm.astype(np.float32, copy=False),
        expression_names=tuple(str(x) for x in names.tolist()),
        nose_tip_index=int(tip), landmarks=landmarks, path=p)


def check_expressions(model: MorphableModel, expressions) -> tuple[str, ...]:
    """Validate expression names against `ALL_EXPRESSIONS` and the model's blendshapes."""
    out = tuple(expressions)
    if not out:
        raise ConfigError("no expressions given")
    if len(set(out)) != len(out):
        raise ConfigError(f"expressions repeat: {', '.join(out)}")
    for e in out:
        if e not in EXPRESSION_BLENDSHAPES:
            raise ConfigError(f"unknown expression {e!r}; known: {', '.join(ALL_EXPRESSIONS)}")
        missing = [b for b in EXPRESSION_BLENDSHAPES[e] if b not in model.expression_names]
        if missing:
            raise ModelFileError(f"{model.path}: array 'expression_names' lacks the blendshapes "
                                 f"{', '.join(missing)} that expression {e!r} needs")
    return out


def expression_weights(model: MorphableModel, expression: str,
                       intensity: float = 1.0) -> np.ndarray:
    """Blendshape weights (e,) of a named expression (`EXPRESSION_BLENDSHAPES`)."""
    check_expressions(model, [expression])
    w = np.zeros(len(model.expression_names))
    index = {name: i for i, name in enumerate(model.expression_names)}
    for name, value in EXPRESSION_BLENDSHAPES[expression].items():
        w[index[name]] = value * float(intensity)
    return w


def sample_identity(model: MorphableModel, rng: np.random.Generator,
                    n_modes: int | None = None) -> np.ndarray:
    """Identity weights (k,): ``N(0, 1)`` for the first `n_modes` modes, zero after."""
    k = model.n_identity_modes
    n_modes = k if n_modes is None else int(n_modes)
    if not 0 <= n_modes <= k:
        raise ConfigError(f"n_modes must lie in [0, {k}] for {model.path}, got {n_modes}")
    w = np.zeros(k)
    w[:n_modes] = rng.standard_normal(n_modes)
    return w


def model_face(model: MorphableModel, identity: np.ndarray, expression: str = "neutral",
               intensity: float = 1.0) -> np.ndarray:
    """Vertices (n, 3) of the face with identity weights `identity` (k,), mm."""
    identity = np.asarray(identity, dtype=np.float64)
    if identity.shape != (model.n_identity_modes,):
        raise ConfigError(f"identity weights must have shape ({model.n_identity_modes},), "
                          f"got {identity.shape}")
    v = model.neutral + np.tensordot(identity, model.identity_modes.astype(np.float64), axes=1)
    w = expression_weights(model, expression, intensity)
    nz = np.flatnonzero(w)
    if len(nz):
        v = v + np.tensordot(w[nz], model.expression_modes[nz].astype(np.float64), axes=1)
    return v


def model_landmarks(model: MorphableModel, vertices: np.ndarray) -> dict[str, np.ndarray]:
    """The range scanner's landmarks (`facegeo.data.range_scanner.LANDMARK_OFFSETS`) of a
    face with the model's 68 Multi-PIE landmarks: the eye centres (means of points 36-41 and
    42-47, 0-based), the mouth (mean of 48-67), the chin (8) and a forehead point 25 mm above
    the brows (mean of 17-26). Empty when the model has no 68 landmarks (the scanner then
    places them from the nose tip).

    Parameters
    ----------
    model : MorphableModel
    vertices : (n, 3) float, mm
        The face (`model_face`).

    Returns
    -------
    dict of str to (3,) float64
    """
    lm = model.landmarks
    if lm is None or len(lm) != 68:
        return {}
    p = np.asarray(vertices, dtype=np.float64)[lm]
    return {"eye_right": p[36:42].mean(axis=0), "eye_left": p[42:48].mean(axis=0),
            "mouth": p[48:68].mean(axis=0), "chin": p[8].copy(),
            "forehead": p[17:27].mean(axis=0) + np.array([0.0, 25.0, 0.0])}


def morph_scan(model: MorphableModel, seed: int, subject: int, expression: str, *,
               n_modes: int | None = None,
               scanner: ScannerSettings | RangeScannerSettings | None = None,
               intensity_range: tuple[float, float] = INTENSITY_RANGE,
               name: str = "<morph>") -> tuple[ScanResult, np.ndarray]:
    """One simulated scan of model subject number `subject` (1-based).

    The identity weights come from ``scan_rng(seed, subject, None)``, the intensity and
    the scanner effects from the scan's own generator (see `facegeo.data.synthetic.scan_rng`).
    `scanner` chooses the scanner: `ScannerSettings` (or None) the mesh scanner
    (`facegeo.data.scanner.apply_scanner`), `RangeScannerSettings` the range scanner
    (`facegeo.data.range_scanner.range_scan`, with `model_landmarks`).

    Returns
    -------
    scan : ScanResult
    identity : (k,) float64
        The identity weights.
    """
    check_expressions(model, [expression])
    identity = sample_identity(model, scan_rng(seed, subject, None, _SEED_TAG, ALL_EXPRESSIONS),
                               n_modes)
    rng = scan_rng(seed, subject, expression, _SEED_TAG, ALL_EXPRESSIONS)
    intensity = 0.0 if expression == "neutral" else float(rng.uniform(*intensity_range))
    v = model_face(model, identity, expression, intensity)
    mesh = Mesh(v, model.triangles, name=name)
    landmarks = model_landmarks(model, v) if isinstance(scanner, RangeScannerSettings) else None
    return scan_with(mesh, v[model.nose_tip_index], rng, scanner, landmarks), identity


#: An expression whose ``jawOpen`` weight is at least this opens the mouth (lips apart, the
#: inside of the mouth in view): ``open``, ``surprise``, ``shout``; ``scared`` (0.3) keeps
#: the lips nearly together.
MOUTH_OPEN_JAW = 0.5


def mouth_state(expression: str) -> str:
    """``open`` or ``closed``: the manifest's ``mouth`` of a scan of `expression` (by its
    nominal ``jawOpen`` weight, `MOUTH_OPEN_JAW`)."""
    jaw = EXPRESSION_BLENDSHAPES.get(expression, {}).get("jawOpen", 0.0)
    return "open" if jaw >= MOUTH_OPEN_JAW else "closed"


def generate_morph(model_path: str | Path, out: str | Path, n_subjects: int,
                   expressions=EXPRESSIONS, seed: int = 0, *, n_modes: int | None = None,
                   scanner: ScannerSettings | RangeScannerSettings | None = None,
                   intensity_range: tuple[float, float] = INTENSITY_RANGE,
                   show_progress: bool | None = None) -> list[dict[str, str]]:
    """Write a morphable-model data set: ``out/scans/<scan_id>.ply``, ``out/manifest.csv``,
    ``out/truth.csv`` (see `facegeo.data.scanner.write_scans`).

    Parameters
    ----------
    model_path : path
        The model ``.npz`` file (`load_model`).
    out : path
    n_subjects : int
    expressions : sequence of str
        Names from `ALL_EXPRESSIONS` (default `EXPRESSIONS`).
    seed : int
        The same seed gives byte-identical files.
    n_modes : int, optional
        Use only the first `n_modes` identity modes (default all).
    scanner : ScannerSettings or RangeScannerSettings, optional
        The mesh scanner (default) or the range scanner (which adds ``out/views.csv``).
    intensity_range : (float, float)
    show_progress : bool, optional

    Returns
    -------
    list of dict
        The manifest rows.
    """
    model = load_model(model_path)
    expressions = check_expressions(model, expressions)
    subjects = subject_ids(n_subjects)
    sample_identity(model, np.random.default_rng(0), n_modes)   # validates n_modes
    scan_rng(seed, 1, None)                                      # validates the seed

    def scans():
        for i, sid in enumerate(subjects, start=1):
            for e in expressions:
                scan_id = f"{sid}_{e}"
                scan, _ = morph_scan(model, seed, i, e, n_modes=n_modes, scanner=scanner,
                                     intensity_range=intensity_range, name=scan_id)
                yield GeneratedScan(scan_id, sid, e, scan, mouth=mouth_state(e))

    return write_scans(out, scans(), total=len(subjects) * len(expressions),
                       desc="morph", show_progress=show_progress)


__all__ = ["ALL_EXPRESSIONS", "EXPRESSIONS", "EXPRESSION_BLENDSHAPES", "INTENSITY_RANGE",
           "MOUTH_OPEN_JAW", "MorphableModel", "STRONG_EXPRESSIONS", "check_expressions",
           "expression_weights", "generate_morph", "load_model", "model_face",
           "model_landmarks", "morph_scan", "mouth_state", "sample_identity"]
