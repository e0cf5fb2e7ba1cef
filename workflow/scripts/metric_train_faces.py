"""metric_train_faces: the training scans through pre-processing, frame and curves (at the
evaluated set's K, N and L) in one job, scans in parallel processes -> a stacked faces store
and the canonical meshes (for the ICP statistics of fusion). A scan whose curves cannot be
extracted at L is left out and listed in the summary."""

import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from _helpers import log_to, read_table, write_faces, write_json

log_to(snakemake)  # noqa: F821
smk = snakemake  # noqa: F821

from facegeo.core.atomic import atomic_output  # noqa: E402
from facegeo.core.errors import FacegeoError  # noqa: E402
from facegeo.io.meshes import read_mesh, write_mesh  # noqa: E402
from facegeo.curves.pipeline import (CurveOptions, default_min_levels, scan_attrs,  # noqa: E402
                              scan_to_face)
from facegeo.mesh.preprocess import PreprocessOptions  # noqa: E402

scans = read_table(smk.input.scans, all_text=True)
level = float(json.loads(Path(smk.input.max_level).read_text())["max_level"])
cfg = dict(smk.params.curves)
min_levels = cfg.get("min_levels")
if min_levels is None:
    min_levels = default_min_levels(int(cfg["levels"]))
options = CurveOptions(n_levels=int(cfg["levels"]), n_samples=int(cfg["points"]),
                       max_level=level, distance=cfg["distance"], extraction=cfg["extraction"],
                       min_levels=int(min_levels))
pre = PreprocessOptions(**smk.params.preprocess)
max_bytes = int(smk.params.max_file_mib) * 2 ** 20


def nose_tip(row):
    vals = [row.get(k, "") for k in ("nose_x", "nose_y", "nose_z")]
    if all(str(v).strip() not in ("", "nan") for v in vals):
        return [float(v) for v in vals]
    return None


def one(row):
    try:
        result = scan_to_face(read_mesh(row["path"], max_bytes=max_bytes), preprocess_options=pre,
                              curve_options=options, nose_tip=nose_tip(row))
    except FacegeoError as exc:
        return row["scan_id"], None, None, f"{type(exc).__name__}: {exc}"
    face = result.face
    face.attrs = {**scan_attrs(row["path"], row["scan_id"], row["subject"], row["expression"]),
                  **face.attrs}
    return row["scan_id"], face, result.mesh, None


rows = scans.to_dict("records")
workers = max(1, min(int(smk.threads), len(rows)))
with ProcessPoolExecutor(max_workers=workers,
                         mp_context=multiprocessing.get_context("fork")) as pool:
    results = list(pool.map(one, rows))
faces = [r[1] for r in results if r[1] is not None]
skipped = {r[0]: r[3] for r in results if r[1] is None}
if len({f.attrs["subject"] for f in faces}) < 2:
    raise SystemExit(f"metric.train: fewer than 2 training subjects could be processed "
                     f"({len(faces)} of {len(rows)} scans; failures: {skipped})")
with atomic_output(smk.output.meshes, directory=True) as tmp:
    tmp.mkdir(parents=True, exist_ok=True)
    for scan_id, face, mesh, _ in results:
        if face is not None:
            write_mesh(tmp / f"{scan_id}.ply", mesh)
write_faces(smk.output.store, faces)
write_json(smk.output.summary, {
    "n_scans": len(rows), "processed": [f.attrs["scan_id"] for f in faces],
    "skipped": skipped, "max_level": level, "levels": int(cfg["levels"]),
    "points": int(cfg["points"])})
print(f"{len(faces)} of {len(rows)} training scans processed at L = {level:.2f} mm "
      f"({workers} processes); skipped: {sorted(skipped) or 'none'}")
