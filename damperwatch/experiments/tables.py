"""Result tables: written as CSV (units in the column names) and shown as Markdown."""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

from damperwatch.atomic import atomic_output

__all__ = ["Table", "markdown_table"]


def _cell(value: object) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(float(value))
    return str(value)


@dataclass(frozen=True)
class Table:
    """A named table: one row per record, the same keys in every row.

    Parameters
    ----------
    name : str
        File stem, e.g. ``"figure8_damping_ratio"``; written as ``<name>.csv``.
    title : str
        One-line description for the report.
    rows : sequence of dict
        Column name -> value.  Column names carry their unit
        (``rms_closed_form_m_s2``, ``speed_km_h``, ``increase_..._percent``).
    """

    name: str
    title: str
    rows: Sequence[dict]

    @property
    def columns(self) -> list[str]:
        """Column names, in the order of the first row."""
        return list(self.rows[0]) if self.rows else []

    def write_csv(self, folder: str | os.PathLike) -> str:
        """Write ``<folder>/<name>.csv`` atomically (full float precision); return its path.

        Parameters
        ----------
        folder : str or os.PathLike
            Existing folder to write into.
        """
        path = os.path.join(folder, f"{self.name}.csv")
        with atomic_output(path) as tmp, open(tmp, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(self.columns)
            for row in self.rows:
                writer.writerow([_cell(row[c]) for c in self.columns])
        return path


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[object]],
                   digits: int = 3) -> str:
    """A Markdown table; floats rounded to ``digits`` decimals.

    Parameters
    ----------
    header : sequence of str
    rows : sequence of sequences
        One value per header entry.
    digits : int
        Decimals for floats.
    """
    def fmt(v: object) -> str:
        if isinstance(v, float):
            return "" if math.isnan(v) else f"{v:.{digits}f}"
        return str(v)

    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)
