"""Scan tables (manifests): which scan file belongs to which subject and expression.

A manifest is a CSV (``.csv``) or TSV (``.tsv``, ``.tab``; other endings are sniffed
from the header line) with one row per scan:

=============  ========  ===============================================================
column         required  meaning
=============  ========  ===============================================================
``scan_id``    yes       unique id, ``[A-Za-z0-9][A-Za-z0-9._-]*``, at most 100
                         characters (safe as a file name and a Snakemake wildcard value);
                         ids that differ only in letter case are refused (they name one
                         file on macOS, Windows and SMB shares)
``subject``    yes       identity label (non-empty, at most 100 characters; labels that
                         differ only in letter case are refused, as for ids)
``expression`` yes       expression label (non-empty), e.g. ``neutral``, ``smile``
``path``       yes       scan file, relative to the manifest's folder (or absolute, but
                         inside that folder); any format `facegeo.io.meshes.read_mesh` reads
``session``    no        acquisition session label (may be empty)
``units``      no        the scan file's units: ``mm``, ``cm``, ``m`` or ``auto`` (decided
                         from its extent, `facegeo.mesh.units`); empty: the data set's
                         ``dataset.units``
``nose_x``,    no        a known nose tip in scan coordinates, mm; the three columns come
``nose_y``,              together, and a row gives all three or none
``nose_z``
``yaw``        no        the head's turn away from the sensor, degrees in [-180, 180] (empty:
                         not known); recognition reports rates per bin of ``|yaw|``
``mouth``      no        ``open`` or ``closed`` (empty: not known); recognition reports the
                         open-mouth probes apart
=============  ========  ===============================================================

Any other column is an error (a misspelt column would otherwise be ignored silently).
No path may leave the data-set folder, after resolving ``..`` and symbolic links.

`write_manifest` writes the canonical CSV atomically; `write_truth` / `read_truth`
do the same for ``truth.csv`` (``scan_id,nose_x,nose_y,nose_z``) of generated data sets.
"""

from __future__ import annotations

import csv
import io as _stdio
import math
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from facegeo.core.atomic import write_text
from facegeo.core.errors import ManifestError, MeshReadError
from facegeo.io.meshes import SUPPORTED_EXTENSIONS, mesh_format
from facegeo.mesh.units import UNITS

#: Columns every manifest has, in canonical order.
REQUIRED_COLUMNS = ("scan_id", "subject", "expression", "path")
#: Columns a manifest may have, in canonical order.
OPTIONAL_COLUMNS = ("session", "units", "nose_x", "nose_y", "nose_z", "yaw", "mouth")
#: All known columns.
KNOWN_COLUMNS = REQUIRED_COLUMNS + OPTIONAL_COLUMNS
#: Columns of ``truth.csv``.
TRUTH_COLUMNS = ("scan_id", "nose_x", "nose_y", "nose_z")
NOSE_COLUMNS = ("nose_x", "nose_y", "nose_z")
#: Values of the ``mouth`` column (or empty: not known).
MOUTH_STATES = ("open", "closed")

#: Allowed scan ids: safe as file names (no separators, not hidden, no ``..``) and as
#: Snakemake wildcard values.
SCAN_ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
#: Longest scan id (and subject label): ids name files such as ``<id>.zarr``, whose
#: temporaries (``.<id>.zarr.<8 random>.tmp``) must stay within the 255 bytes a file name may
#: have, with room for the longest suffix the workflow adds.
SCAN_ID_MAX_LENGTH = 100


def _delimiter(path: Path, header: str) -> str:
    ext = path.suffix.lower()
    if ext == ".csv":
        return ","
    if ext in (".tsv", ".tab"):
        return "\t"
    return "\t" if header.count("\t") > header.count(",") else ","


def check_scan_id(scan_id: str, where: str = "scan id") -> str:
    """Return `scan_id` when it is a safe id, else raise `ManifestError` naming `where`."""
    if not isinstance(scan_id, str) or not SCAN_ID_PATTERN.fullmatch(scan_id):
        raise ManifestError(
            f"{where}: scan id {scan_id!r} is not allowed; ids must match "
            f"{SCAN_ID_PATTERN.pattern} (letters, digits, '.', '_', '-'; not starting with "
            "'.', '_' or '-')")
    if len(scan_id) > SCAN_ID_MAX_LENGTH:
        raise ManifestError(f"{where}: scan id {scan_id[:20]!r}... is {len(scan_id)} characters "
                            f"long; ids name files, and may have at most "
                            f"{SCAN_ID_MAX_LENGTH}")
    return scan_id


class _CaseCheck:
    """Refuses a value that equals an earlier one but for letter case: ``S01`` and ``s01``
    are two files on Linux and one on macOS, Windows and SMB shares."""

    def __init__(self, what: str):
        self.what, self.seen = what, {}

    def check(self, value: str, where: str, first_where: str) -> None:
        key = value.casefold()
        earlier = self.seen.setdefault(key, (value, first_where))
        if earlier[0] != value:
            raise ManifestError(f"{where}: {self.what} {value!r} and {earlier[0]!r} "
                                f"({earlier[1]}) differ only in letter case; they would name "
                                f"the same file on macOS, Windows and SMB shares")


def _inside(path: Path, root: Path) -> bool:
    try:
        path.relative_to(root)
    except ValueError:
        return False
    return True


def read_manifest(path: str | os.PathLike, *, check_files: bool = True) -> pd.DataFrame:
    """Read and validate a scan table.

    Parameters
    ----------
    path : path-like
        The manifest (CSV or TSV). Its folder is the data-set folder.
    check_files : bool
        Require every scan file to exist (and to be a regular file).

    Returns
    -------
    pandas.DataFrame
        One row per scan in file order, columns `REQUIRED_COLUMNS` then the optional
        columns present (in `OPTIONAL_COLUMNS` order). ``path`` holds absolute, resolved
        paths (str); ``nose_*`` and ``yaw`` are float64 (NaN where a row gives none); the
        others str.
        ``df.attrs`` holds ``"manifest"`` (the manifest's absolute path) and ``"root"``
        (the resolved data-set folder).

    Raises
    ------
    ManifestError
        Missing or empty file, missing/unknown/duplicate columns, rows with the wrong
        number of fields, empty or unsafe or duplicate scan ids, empty labels, bad nose
        coordinates, paths leaving the data-set folder, unsupported file types, or
        (with `check_files`) missing scan files. The message names the manifest and the
        line number (the header is line 1).
    """
    path = Path(path)
    name = str(path)
    if not path.is_file():
        raise ManifestError(f"{name}: no such manifest file" if not path.exists()
                            else f"{name}: not a regular file")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ManifestError(f"{name}: not UTF-8 text ({exc})") from None
    if not text.strip():
        raise ManifestError(f"{name}: manifest is empty (expected a header line "
                            f"{','.join(REQUIRED_COLUMNS)})")
    first = text.lstrip("\r\n").splitlines()[0]
    delim = _delimiter(path, first)
    reader = csv.reader(_stdio.StringIO(text, newline=""), delimiter=delim, strict=True)
    header: list[str] | None = None
    header_line = 0
    rows: list[tuple[int, list[str]]] = []
    try:
        for fields in reader:
            if not fields or all(not f.strip() for f in fields):
                continue
            if header is None:
                header = [f.strip() for f in fields]
                header_line = reader.line_num
            else:
                rows.append((reader.line_num, [f.strip() for f in fields]))
    except csv.Error as exc:
        raise ManifestError(f"{name}: line {reader.line_num}: malformed "
                            f"{'TSV' if delim == chr(9) else 'CSV'} ({exc})") from None
    assert header is not None
    where_header = f"{name}: line {header_line} (header)"
    dup = sorted({c for c in header if header.count(c) > 1})
    if dup:
        raise ManifestError(f"{where_header}: duplicate columns {dup}")
    unknown = [c for c in header if c not in KNOWN_COLUMNS]
    if unknown:
        raise ManifestError(
            f"{where_header}: unknown columns {unknown}; known columns are "
            f"{', '.join(KNOWN_COLUMNS)} (required: {', '.join(REQUIRED_COLUMNS)})")
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise ManifestError(f"{where_header}: missing required columns {missing} "
                            f"(the header must contain {', '.join(REQUIRED_COLUMNS)})")
    nose = [c for c in NOSE_COLUMNS if c in header]
    if nose and len(nose) != 3:
        raise ManifestError(f"{where_header}: nose columns come together; found {nose}, "
                            f"need all of {', '.join(NOSE_COLUMNS)}")
    if not rows:
        raise ManifestError(f"{name}: manifest has a header but no scans")
    columns = [c for c in KNOWN_COLUMNS if c in header]
    col = {c: header.index(c) for c in columns}
    root = path.resolve().parent
    seen: dict[str, int] = {}
    ids_case, subjects_case = _CaseCheck("scan ids"), _CaseCheck("subject labels")
    out: dict[str, list] = {c: [] for c in columns}
    for line, fields in rows:
        where = f"{name}: line {line}"
        if len(fields) != len(header):
            raise ManifestError(f"{where}: {len(fields)} fields, but the header has "
                                f"{len(header)} columns")
        value = {c: fields[col[c]] for c in columns}
        sid = value["scan_id"]
        if not sid:
            raise ManifestError(f"{where}: empty scan_id")
        check_scan_id(sid, where)
        where = f"{where} (scan_id {sid!r})"
        if sid in seen:
            raise ManifestError(f"{where}: duplicate scan_id, first used on line {seen[sid]}")
        seen[sid] = line
        ids_case.check(sid, where, f"line {line}")
        for c in ("subject", "expression"):
            if not value[c]:
                raise ManifestError(f"{where}: empty {c}")
        if len(value["subject"]) > SCAN_ID_MAX_LENGTH:
            raise ManifestError(f"{where}: subject label {value['subject'][:20]!r}... is "
                                f"{len(value['subject'])} characters long; labels name files, "
                                f"and may have at most {SCAN_ID_MAX_LENGTH}")
        subjects_case.check(value["subject"], where, f"line {line}")
        if "units" in value and value["units"] and value["units"] not in UNITS:
            raise ManifestError(f"{where}: units {value['units']!r} is not one of "
                                f"{', '.join(UNITS)} (or empty for the data set's units)")
        if nose:
            given = [value[c] for c in NOSE_COLUMNS]
            if all(not g for g in given):
                coords = [math.nan] * 3
            elif any(not g for g in given):
                raise ManifestError(f"{where}: give all three of nose_x, nose_y, nose_z or none")
            else:
                try:
                    coords = [float(g) for g in given]
                except ValueError:
                    raise ManifestError(f"{where}: nose coordinates {given} are not numbers") \
                        from None
                if not all(math.isfinite(v) for v in coords):
                    raise ManifestError(f"{where}: nose coordinates {given} are not finite")
            for c, v in zip(NOSE_COLUMNS, coords):
                value[c] = v
        if "yaw" in value:
            value["yaw"] = _yaw(value["yaw"], where)
        if "mouth" in value and value["mouth"] not in ("", *MOUTH_STATES):
            raise ManifestError(f"{where}: mouth {value['mouth']!r} is not one of "
                                f"{', '.join(MOUTH_STATES)} (or empty: not known)")
        raw = value["path"]
        if not raw:
            raise ManifestError(f"{where}: empty path")
        scan = Path(raw)
        if not scan.is_absolute():
            scan = path.parent / scan
        resolved = Path(os.path.realpath(scan))
        if not _inside(resolved, root):
            raise ManifestError(f"{where}: path {raw!r} leaves the data-set folder {root} "
                                f"(it resolves to {resolved})")
        try:
            mesh_format(resolved)
        except MeshReadError:
            raise ManifestError(f"{where}: path {raw!r} has an unsupported file type; "
                                f"supported: {', '.join(SUPPORTED_EXTENSIONS)} (or .gz)") from None
        if check_files:
            if not resolved.exists():
                raise ManifestError(f"{where}: scan file {raw!r} does not exist ({resolved})")
            if not resolved.is_file():
                raise ManifestError(f"{where}: scan path {raw!r} is not a regular file")
        value["path"] = str(resolved)
        for c in columns:
            out[c].append(value[c])
    df = pd.DataFrame({c: (np.asarray(out[c], dtype=np.float64) if c in (*NOSE_COLUMNS, "yaw")
                           else out[c]) for c in columns})
    df.attrs["manifest"] = str(path.resolve())
    df.attrs["root"] = str(root)
    return df


def _cell(row: Mapping, key: str) -> str | None:
    """The stripped text of cell `key` of a scan-table row, None when absent or empty (a
    table read back from CSV holds ``""`` or NaN there)."""
    value = row.get(key) if hasattr(row, "get") else None
    if value is None:
        return None
    text = str(value).strip()
    return None if text in ("", "nan") else text


def scan_options(row: Mapping, default_units: str) -> dict:
    """The per-scan options a scan-table row gives (its optional columns).

    Parameters
    ----------
    row : mapping or pandas.Series
        A row of a scan table (`read_manifest`, or the workflow's ``scans.csv`` read back).
    default_units : str
        The data set's units (``dataset.units``), for a row without a ``units`` cell.

    Returns
    -------
    dict
        ``units``: the row's ``units`` cell, else `default_units`; ``nose_tip``: the row's
        ``nose_x, nose_y, nose_z`` as three floats (scan coordinates, in the scan file's
        units), or None when the row gives none.
    """
    nose = [_cell(row, c) for c in NOSE_COLUMNS]
    return {"units": _cell(row, "units") or default_units,
            "nose_tip": [float(v) for v in nose] if all(v is not None for v in nose) else None}


def check_subjects(table: pd.DataFrame, source: str) -> None:
    """Raise `ManifestError` naming `source` when a subject label is not usable as a file name
    (the workflow names files by subject, ``results/means/<subject>.zarr``): labels must match
    `SCAN_ID_PATTERN`, as scan ids do."""
    bad = [s for s in table["subject"].astype(str).unique() if not SCAN_ID_PATTERN.fullmatch(s)]
    if bad:
        raise ManifestError(f"{source}: subject label {bad[0]!r} is not usable as a file name "
                            f"(allowed: {SCAN_ID_PATTERN.pattern})")


def _format_value(value) -> str:
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return "" if math.isnan(value) else repr(value)
    if isinstance(value, (np.integer,)):
        return str(int(value))
    return "" if value is None else str(value)


def _rows_list(rows) -> list[Mapping]:
    if isinstance(rows, pd.DataFrame):
        return rows.to_dict(orient="records")
    return [dict(r) for r in rows]


def _csv_text(columns: list[str], records: list[list[str]]) -> str:
    buf = _stdio.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    writer.writerows(records)
    return buf.getvalue()


def _yaw(text: str, where: str) -> float:
    """A ``yaw`` cell: degrees in [-180, 180], or NaN when empty."""
    if not text:
        return math.nan
    try:
        yaw = float(text)
    except ValueError:
        raise ManifestError(f"{where}: yaw {text!r} is not a number of degrees") from None
    if not (math.isfinite(yaw) and -180.0 <= yaw <= 180.0):
        raise ManifestError(f"{where}: yaw {text!r} is not within [-180, 180] degrees")
    return yaw


def write_manifest(path: str | os.PathLike,
                   rows: Iterable[Mapping] | pd.DataFrame) -> None:
    """Write a manifest as canonical CSV, atomically and byte-deterministically.

    Parameters
    ----------
    path : path-like
        Destination, usually ``DIR/manifest.csv``.
    rows : iterable of mappings, or DataFrame
        Each with ``scan_id``, ``subject``, ``expression``, ``path`` and optionally
        the keys of `OPTIONAL_COLUMNS` (columns appear when any row has them). A path
        may be absolute or relative to the manifest's folder; it is written relative
        to that folder with ``/`` separators. Rows keep their order.

    Raises
    ------
    ManifestError
        Missing or unknown keys, unsafe or duplicate scan ids, empty labels, or a path
        outside the manifest's folder.
    """
    path = Path(path)
    name = str(path)
    records = _rows_list(rows)
    if not records:
        raise ManifestError(f"{name}: no rows to write")
    keys: set[str] = set()
    for r in records:
        keys.update(r.keys())
    unknown = sorted(keys - set(KNOWN_COLUMNS))
    if unknown:
        raise ManifestError(f"{name}: unknown columns {unknown}; known columns are "
                            f"{', '.join(KNOWN_COLUMNS)}")
    nose = [c for c in NOSE_COLUMNS if c in keys]
    if nose and len(nose) != 3:
        raise ManifestError(f"{name}: nose columns come together; rows have {nose}, need all "
                            f"of {', '.join(NOSE_COLUMNS)}")
    columns = list(REQUIRED_COLUMNS) + [c for c in OPTIONAL_COLUMNS if c in keys]
    root = Path(os.path.realpath(path.parent if str(path.parent) else "."))
    seen: set[str] = set()
    ids_case, subjects_case = _CaseCheck("scan ids"), _CaseCheck("subject labels")
    lines = []
    for i, r in enumerate(records):
        where = f"{name}: row {i}"
        for c in REQUIRED_COLUMNS:
            if c not in r or _format_value(r[c]) == "":
                raise ManifestError(f"{where}: missing {c}")
        sid = check_scan_id(str(r["scan_id"]), where)
        if sid in seen:
            raise ManifestError(f"{where}: duplicate scan_id {sid!r}")
        seen.add(sid)
        ids_case.check(sid, where, f"row {i}")
        subjects_case.check(_format_value(r["subject"]), where, f"row {i}")
        scan = Path(str(r["path"]))
        absolute = Path(os.path.realpath(scan if scan.is_absolute() else root / scan))
        if not _inside(absolute, root):
            raise ManifestError(f"{where} (scan_id {sid!r}): path {str(r['path'])!r} lies "
                                f"outside the manifest's folder {root}")
        rel = absolute.relative_to(root).as_posix()
        values = dict(r)
        values["path"] = rel
        lines.append([_format_value(values.get(c)) for c in columns])
    write_text(path, _csv_text(columns, lines))


def write_truth(path: str | os.PathLike, rows: Iterable[Mapping] | pd.DataFrame) -> None:
    """Write ``truth.csv`` (``scan_id,nose_x,nose_y,nose_z``, mm) atomically.

    Parameters
    ----------
    path : path-like
    rows : iterable of mappings, or DataFrame
        Each with ``scan_id`` and finite ``nose_x``, ``nose_y``, ``nose_z``; other
        keys are ignored.
    """
    path = Path(path)
    name = str(path)
    records = _rows_list(rows)
    seen: set[str] = set()
    lines = []
    for i, r in enumerate(records):
        where = f"{name}: row {i}"
        sid = check_scan_id(str(r.get("scan_id", "")), where)
        if sid in seen:
            raise ManifestError(f"{where}: duplicate scan_id {sid!r}")
        seen.add(sid)
        try:
            coords = [float(r[c]) for c in NOSE_COLUMNS]
        except (KeyError, TypeError, ValueError):
            raise ManifestError(f"{where} (scan_id {sid!r}): needs numeric "
                                f"{', '.join(NOSE_COLUMNS)}") from None
        if not all(math.isfinite(v) for v in coords):
            raise ManifestError(f"{where} (scan_id {sid!r}): nose coordinates not finite")
        lines.append([sid] + [repr(v) for v in coords])
    write_text(path, _csv_text(list(TRUTH_COLUMNS), lines))


def read_truth(path: str | os.PathLike) -> pd.DataFrame:
    """Read ``truth.csv``: columns exactly `TRUTH_COLUMNS`, unique safe ids, finite floats.

    Returns
    -------
    pandas.DataFrame
        Indexed by ``scan_id``, float64 columns ``nose_x, nose_y, nose_z`` (mm).
    """
    path = Path(path)
    name = str(path)
    if not path.is_file():
        raise ManifestError(f"{name}: no such truth file")
    text = path.read_text(encoding="utf-8-sig")
    reader = csv.reader(_stdio.StringIO(text, newline=""))
    header = None
    ids, coords = [], []
    seen: dict[str, int] = {}
    for fields in reader:
        if not fields or all(not f.strip() for f in fields):
            continue
        fields = [f.strip() for f in fields]
        if header is None:
            header = fields
            if tuple(header) != TRUTH_COLUMNS:
                raise ManifestError(f"{name}: line {reader.line_num}: header {header} must be "
                                    f"{', '.join(TRUTH_COLUMNS)}")
            continue
        where = f"{name}: line {reader.line_num}"
        if len(fields) != 4:
            raise ManifestError(f"{where}: {len(fields)} fields, expected 4")
        sid = check_scan_id(fields[0], where)
        if sid in seen:
            raise ManifestError(f"{where}: duplicate scan_id {sid!r}, first on line {seen[sid]}")
        seen[sid] = reader.line_num
        try:
            xyz = [float(v) for v in fields[1:]]
        except ValueError:
            raise ManifestError(f"{where}: nose coordinates {fields[1:]} are not numbers") from None
        if not all(math.isfinite(v) for v in xyz):
            raise ManifestError(f"{where}: nose coordinates {fields[1:]} are not finite")
        ids.append(sid)
        coords.append(xyz)
    if header is None:
        raise ManifestError(f"{name}: truth file is empty")
    arr = np.asarray(coords, dtype=np.float64).reshape(-1, 3)
    df = pd.DataFrame(arr, columns=list(NOSE_COLUMNS), index=pd.Index(ids, name="scan_id"))
    return df
