"""Reading the CSV/TSV tables facegeo writes (scan tables, ranks, CMC and ROC, Karcher
distances, rejections) with ids and labels as text, and writing a long table in pieces.

pandas reads ``NA``, ``null``, ``None``, ``nan`` (and a dozen other words) as a missing value
by default, so a scan or subject of that name would become NaN on the way through a table and
break whatever looks it up later. Every table is read here: the id and label columns
(`TEXT_COLUMNS`) are always strings, nothing in them is ever missing, and only an empty cell
or ``nan`` in a numeric column is NaN (what `pandas.DataFrame.to_csv` writes for NaN).
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import pandas as pd

from facegeo.core.errors import TableError

__all__ = ["TEXT_COLUMNS", "read_table", "write_table_pieces"]

#: Columns that hold ids, labels, paths or messages in facegeo's tables.
TEXT_COLUMNS = ("scan_id", "subject", "expression", "session", "path", "units", "method",
                "step", "reason", "status", "source", "probe", "gallery", "sha256", "rule",
                "missing")

#: What counts as a missing number in a numeric column.
_MISSING = ["", "nan", "NaN", "-nan"]


def read_table(path: str | os.PathLike, *, sep: str = ",", all_text: bool = False
               ) -> pd.DataFrame:
    """Read a table with its id and label columns as text.

    Parameters
    ----------
    path : path-like
    sep : str
        ``","`` (CSV) or ``"\\t"`` (TSV).
    all_text : bool
        Read every column as text (``str``, empty cells ``""``), as the scan-table scripts
        do; otherwise the columns of `TEXT_COLUMNS` are text and the others numbers where
        pandas can parse them.

    Returns
    -------
    pandas.DataFrame
    """
    import pandas as pd

    try:
        columns = list(pd.read_csv(path, sep=sep, nrows=0, dtype=str).columns)
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise TableError(f"{path}: cannot read the table ({exc})") from None
    text = columns if all_text else [c for c in columns if c in TEXT_COLUMNS]
    na = {c: ([] if c in text else _MISSING) for c in columns}
    try:
        return pd.read_csv(path, sep=sep, dtype={c: str for c in text},
                           keep_default_na=False, na_values=na)
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise TableError(f"{path}: cannot read the table ({exc})") from None


def write_table_pieces(path: str | os.PathLike, pieces: Iterable["pd.DataFrame"]) -> int:
    """Write consecutive pieces of one table as a CSV (no index, ``\\n`` line ends, the
    header once), atomically: the bytes ``pandas.concat(pieces).to_csv(index=False)`` writes,
    without the whole table in memory (e.g. every pair of a large data set,
    `facegeo.eval.recognition.pairs_tables`).

    Returns
    -------
    int
        Rows written.
    """
    from facegeo.core.atomic import atomic_output

    rows = 0
    with atomic_output(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            for k, piece in enumerate(pieces):
                piece.to_csv(fh, index=False, header=(k == 0), lineterminator="\n")
                rows += len(piece)
    return rows
