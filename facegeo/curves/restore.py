"""Restoring missing radial curves (Drira et al. 2013): from the face's own mirror-symmetric
curve, or from a statistical model of the curves at that angle fitted on training faces.

Both take `facegeo.curves.radial.RadialCurves` and return a copy in which the restored curves
are marked ``valid`` with ``restored = "mirror"`` or ``"pca"`` (their ``reasons`` say why they
were missing); `restore_face` does the same to a stored `facegeo.geometry.radial_face.RadialFace`
(which records each curve's reason and available length), so that a workflow can restore
its faces once the model is fitted. Restoration works in the canonical frame, on the curves'
points.

Mirror (`restore_mirror`)
    The face is nearly symmetric about ``x = 0``: a missing curve at ``alpha`` whose partner
    at ``-alpha`` was extracted becomes that partner's mirror image ``(x, y, z) -> (-x, y, z)``.

Model (`RadialCurveModel`)
    Per angle, the mean ``mu`` and the first principal components ``B`` (with variances
    ``lambda_j``) of the training faces' valid curves, as point vectors of length ``3 N``.
    A missing curve keeps the part of its section that exists, from the tip to where it broke
    off (``available`` mm, the samples ``i`` with ``i L / (N - 1) <= available``): the model
    coefficients are the posterior mean given those samples, ``c = argmin |B_o c - (x_o -
    mu_o)|^2 / s^2 + sum_j c_j^2 / lambda_j`` (``s``: `noise`, mm); the observed samples are
    kept and the model's prediction continues them (offset to meet the last observed point).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from facegeo.core.errors import RadialCurveError
from facegeo.curves.radial import RadialCurves
from facegeo.geometry.radial_face import RadialFace

__all__ = ["RadialCurveModel", "restore_mirror", "restore_face", "curves_of_face",
           "mirror_partners", "DEFAULT_NOISE", "DEFAULT_COMPONENTS", "MODEL_FORMAT"]

#: Principal components per angle of a fitted model.
DEFAULT_COMPONENTS = 5

#: The ``format`` entry of a saved model (`RadialCurveModel.save`).
MODEL_FORMAT = "facegeo-radial-curve-model-v1"

#: Noise (mm) of the observed samples in the model fit.
DEFAULT_NOISE = 0.5

#: Two angles are mirror partners when alpha_j = -alpha_k to within this (radians).
ANGLE_TOL = 1e-9


def mirror_partners(angles) -> np.ndarray:
    """For each angle, the index of the angle ``-alpha`` (mod 2 pi), or -1 where none is."""
    a = np.mod(np.asarray(angles, dtype=np.float64), 2 * np.pi)
    b = np.mod(-a, 2 * np.pi)
    diff = np.abs(b[:, None] - a[None, :])
    diff = np.minimum(diff, 2 * np.pi - diff)
    j = np.argmin(diff, axis=1)
    return np.where(diff[np.arange(len(a)), j] <= ANGLE_TOL, j, -1)


def _copy(curves: RadialCurves) -> RadialCurves:
    return replace(curves, points=curves.points.copy(), valid=curves.valid.copy(),
                   reasons=list(curves.reasons), available=curves.available.copy(),
                   restored=list(curves.restored))


def restore_mirror(curves: RadialCurves) -> RadialCurves:
    """Fill each missing curve with the mirror image of its partner at ``-alpha`` where that
    partner was extracted (not itself restored).

    Returns
    -------
    RadialCurves
        A copy; restored curves have ``valid = True`` and ``restored = "mirror"``.
    """
    out = _copy(curves)
    partner = mirror_partners(curves.angles)
    extracted = curves.valid & np.array([r == "" for r in curves.restored])
    flip = np.array([-1.0, 1.0, 1.0])
    for k in np.flatnonzero(~curves.valid):
        j = partner[k]
        if j >= 0 and extracted[j]:
            out.points[k] = curves.points[j] * flip
            out.valid[k] = True
            out.restored[k] = "mirror"
    return out


def _observed(curves: RadialCurves, k: int) -> np.ndarray:
    """The samples of missing curve k that its section covers: (n_obs, 3), on the full
    curve's arc-length grid (the placeholder holds the partial section resampled over its
    own length)."""
    n = curves.points.shape[1]
    L = curves.max_length
    a = float(min(curves.available[k], L))
    s_full = np.arange(n) * L / (n - 1)
    n_obs = max(1, int(np.searchsorted(s_full, a + 1e-9 * L, side="right")))
    if a <= 0:
        return np.zeros((1, 3))
    s_part = np.linspace(0.0, a, n)
    part = curves.points[k]
    return np.stack([np.interp(s_full[:n_obs], s_part, part[:, c]) for c in range(3)], axis=-1)


@dataclass
class RadialCurveModel:
    """Per-angle PCA model of radial curves (module docstring).

    Attributes
    ----------
    angles : (K,) float, radians
    max_length : float, mm
    mean : (K, N, 3) float, mm
    components : (K, C, N, 3) float
        Unit principal directions (zero where an angle had fewer training curves).
    variances : (K, C) float, mm^2
    n_train : (K,) int
        Valid training curves at each angle.
    """

    angles: np.ndarray
    max_length: float
    mean: np.ndarray
    components: np.ndarray
    variances: np.ndarray
    n_train: np.ndarray

    @classmethod
    def fit(cls, faces: list[RadialCurves | RadialFace],
            n_components: int = DEFAULT_COMPONENTS) -> "RadialCurveModel":
        """Fit on the valid, not restored, curves of training faces (same angles, N, L):
        `RadialCurves` or `RadialFace`, anything with ``angles``, ``points``, ``valid``,
        ``restored`` and ``max_length``.

        Raises
        ------
        RadialCurveError
            No faces, faces with other angles, lengths or sample counts, an angle with no
            valid training curve, or a bad `n_components`.
        """
        if not faces:
            raise RadialCurveError("a radial curve model needs at least one training face")
        if not (isinstance(n_components, (int, np.integer)) and n_components >= 1):
            raise RadialCurveError(f"n_components must be an integer >= 1, got {n_components!r}")
        ref = faces[0]
        for i, f in enumerate(faces):
            if (f.points.shape != ref.points.shape or f.max_length != ref.max_length
                    or not np.allclose(f.angles, ref.angles)):
                raise RadialCurveError(
                    f"training face {i} has other radial curves (shape {f.points.shape}, "
                    f"L {f.max_length}) than face 0 (shape {ref.points.shape}, L "
                    f"{ref.max_length}), or other angles")
        K, N, _ = ref.points.shape
        pts = np.stack([f.points for f in faces])                      # (m, K, N, 3)
        use = np.stack([f.valid & np.array([r == "" for r in f.restored]) for f in faces])
        n_train = use.sum(axis=0)
        if (n_train == 0).any():
            k = int(np.flatnonzero(n_train == 0)[0])
            raise RadialCurveError(f"no training face has a valid curve at angle {k} "
                                   f"({np.degrees(ref.angles[k]):.1f} deg)")
        C = int(n_components)
        mean = np.empty((K, N, 3))
        comps = np.zeros((K, C, N, 3))
        var = np.zeros((K, C))
        for k in range(K):
            X = pts[use[:, k], k].reshape(-1, 3 * N)
            mu = X.mean(axis=0)
            mean[k] = mu.reshape(N, 3)
            if len(X) < 2:
                continue
            _, sv, vt = np.linalg.svd(X - mu, full_matrices=False)
            c = min(C, len(sv))
            comps[k, :c] = vt[:c].reshape(c, N, 3)
            var[k, :c] = sv[:c] ** 2 / (len(X) - 1)
        return cls(ref.angles.copy(), float(ref.max_length), mean, comps, var, n_train)

    def restore(self, curves: RadialCurves, noise: float = DEFAULT_NOISE) -> RadialCurves:
        """Fill every missing curve from the model, given the part of it that exists.

        Returns
        -------
        RadialCurves
            A copy; restored curves have ``valid = True`` and ``restored = "pca"``.
        """
        if (curves.points.shape[0] != len(self.angles) or curves.points.shape[1:] != self.mean.shape[1:]
                or curves.max_length != self.max_length or not np.allclose(curves.angles, self.angles)):
            raise RadialCurveError(
                f"the curves (shape {curves.points.shape}, L {curves.max_length}) do not match "
                f"the model (shape {self.mean.shape}, L {self.max_length}) or its angles")
        if not (np.isfinite(noise) and noise > 0):
            raise RadialCurveError(f"noise must be finite and > 0 mm, got {noise!r}")
        out = _copy(curves)
        N = self.mean.shape[1]
        for k in np.flatnonzero(~curves.valid):
            x = _observed(curves, k)
            m = len(x)
            mu = self.mean[k]
            keep = self.variances[k] > 0
            B = self.components[k][keep].reshape(-1, 3 * N).T           # (3N, C')
            lam = self.variances[k][keep]
            pred = mu.copy()
            if B.shape[1]:
                Bo = B.reshape(N, 3, -1)[:m].reshape(3 * m, -1)
                r = (x - mu[:m]).reshape(-1)
                A = Bo.T @ Bo / noise ** 2 + np.diag(1.0 / lam)
                c = np.linalg.solve(A, Bo.T @ r / noise ** 2)
                pred = mu + (B @ c).reshape(N, 3)
            full = pred + (x[-1] - pred[m - 1])
            full[:m] = x
            out.points[k] = full
            out.valid[k] = True
            out.restored[k] = "pca"
        return out

    def save(self, path: str | os.PathLike) -> Path:
        """Write the model to a ``.npz`` file at `path`, atomically."""
        from facegeo.core.atomic import atomic_output

        path = Path(path)
        with atomic_output(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, format=np.array(MODEL_FORMAT), angles=self.angles,
                         max_length=np.float64(self.max_length), mean=self.mean,
                         components=self.components, variances=self.variances,
                         n_train=self.n_train)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "RadialCurveModel":
        """Read a model written by `save`.

        Raises
        ------
        RadialCurveError
            Naming `path`: unreadable, not a model file, or arrays of inconsistent shapes.
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                if "format" not in z.files or str(z["format"]) != MODEL_FORMAT:
                    raise RadialCurveError(f"{path}: not a facegeo radial curve model "
                                           f"(format must be {MODEL_FORMAT!r})")
                arrays = {k: z[k] for k in ("angles", "max_length", "mean", "components",
                                            "variances", "n_train")}
        except RadialCurveError:
            raise
        except (OSError, ValueError, KeyError, EOFError) as exc:
            raise RadialCurveError(f"{path}: cannot read radial curve model "
                                   f"({type(exc).__name__}: {exc})") from None
        K = arrays["angles"].shape[0] if arrays["angles"].ndim == 1 else -1
        mean, comps = arrays["mean"], arrays["components"]
        if (K < 1 or mean.ndim != 3 or mean.shape[0] != K or mean.shape[2] != 3
                or comps.ndim != 4 or comps.shape[0] != K or comps.shape[2:] != mean.shape[1:]
                or arrays["variances"].shape != comps.shape[:2]
                or arrays["n_train"].shape != (K,)):
            raise RadialCurveError(f"{path}: radial curve model arrays of inconsistent shapes")
        return cls(arrays["angles"].astype(np.float64), float(arrays["max_length"]),
                   mean.astype(np.float64), comps.astype(np.float64),
                   arrays["variances"].astype(np.float64), arrays["n_train"].astype(np.int64))


def curves_of_face(face: RadialFace) -> RadialCurves:
    """The `RadialCurves` of a radial face, from its points and the per-curve ``reasons``
    and ``available`` lengths its attributes record (`radial_face_from_canonical`).

    Raises
    ------
    RadialCurveError
        The face's attributes do not record them (one per curve).
    """
    K = len(face.angles)
    reasons, available = face.attrs.get("reasons"), face.attrs.get("available")
    name = face.attrs.get("scan_id", "radial face")
    if (not isinstance(reasons, list) or len(reasons) != K or not isinstance(available, list)
            or len(available) != K):
        raise RadialCurveError(f"{name}: the face does not record each curve's reason and "
                               f"available length (attributes 'reasons' and 'available', "
                               f"{K} each); extract its curves again to restore them")
    return RadialCurves(face.angles.copy(), face.points.copy(), np.asarray(face.valid).copy(),
                        [str(r) for r in reasons], np.asarray(available, dtype=np.float64),
                        float(face.max_length), list(face.restored))


def restore_face(face: RadialFace, restore) -> RadialFace:
    """The face with its missing curves restored.

    Parameters
    ----------
    face : RadialFace
        As `facegeo.curves.radial.radial_face_from_canonical` makes it.
    restore : None, "mirror" or RadialCurveModel
        None returns the face unchanged; ``"mirror"``: `restore_mirror`; a model: its
        `RadialCurveModel.restore` (``"pca"``).

    Returns
    -------
    RadialFace
        A new face; its ``attrs`` ``parameters.restore`` and ``n_restored`` (by method and in
        all) say what was restored.
    """
    if restore is None:
        return face
    if restore == "mirror":
        method, fill = "mirror", restore_mirror
    elif isinstance(restore, RadialCurveModel):
        method, fill = "pca", restore.restore
    else:
        raise RadialCurveError(f"restore must be None, 'mirror' or a RadialCurveModel, got "
                               f"{restore!r}")
    curves = fill(curves_of_face(face))
    counts = curves.describe()
    restored = {r: counts[f"restored ({r})"] for r in ("mirror", "pca")}
    attrs = dict(face.attrs)
    attrs["parameters"] = {**attrs.get("parameters", {}), "restore": method}
    attrs["n_restored"] = {**restored, "total": int(sum(restored.values()))}
    return RadialFace(angles=curves.angles, points=curves.points, valid=curves.valid,
                      max_length=curves.max_length, attrs=attrs, restored=list(curves.restored))
