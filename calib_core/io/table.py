"""A CSV table of numbers: a header line, then rows whose cells the reader asks for by column.

The one reader of the pose, target, campaign and ISO 9283 measurement tables (``compensate``,
``campaign_program``, ``iso9283``). Blank lines and ``#`` comment lines are skipped; errors are
:class:`~calib_core.io.errors.DatasetError` naming the data row (header not counted), the file
line and the column.
"""
from __future__ import annotations

import csv
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from calib_core.io.errors import DatasetError


@dataclass(frozen=True)
class TableRow:
    """One data row of a table.

    Attributes
    ----------
    row : int
        1-based data row (the header is not counted).
    line : int
        1-based line in the file.
    cells : dict of str to str
        Whitespace-stripped cell text by column name.
    """

    row: int
    line: int
    cells: dict[str, str]

    def numbers(self, columns: Sequence[str], *, integer: Sequence[str] = (),
                positive: Sequence[str] = ()) -> list[float]:
        """The finite numbers in ``columns``, in that order.

        Parameters
        ----------
        columns : sequence of str
            Column names, all in the header.
        integer, positive : sequence of str
            Columns whose value must be an integer, or an integer >= 1.

        Raises
        ------
        DatasetError
            Naming the row, line and column of the first cell that is not such a number.
        """
        values = []
        for column in columns:
            text = self.cells[column]
            where = {"row": self.row, "line": self.line, "column": column}
            try:
                value = float(text)
            except ValueError:
                raise DatasetError(f"expected a number, got {text!r}", **where) from None
            if not np.isfinite(value):
                raise DatasetError(f"must be a finite number, got {text!r}", **where)
            if column in positive and (value != round(value) or value < 1):
                raise DatasetError(f"expected a positive integer, got {text!r}", **where)
            if column in integer and value != round(value):
                raise DatasetError(f"expected an integer, got {text!r}", **where)
            values.append(value)
        return values


@dataclass(frozen=True)
class NumberTable:
    """The header and the content lines of a CSV table.

    Attributes
    ----------
    header : list of str
        Whitespace-stripped column names.
    header_line : int
        1-based line of the header in the file.
    body : list of (int, str)
        ``(line number, text)`` of each data row.
    """

    header: list[str]
    header_line: int
    body: list[tuple[int, str]]

    def missing(self, columns: Sequence[str]) -> list[str]:
        """The names in ``columns`` that the header lacks, in order."""
        return [c for c in columns if c not in self.header]

    def has(self, columns: Sequence[str]) -> bool:
        """True when the header holds every name in ``columns``."""
        return not self.missing(columns)

    def rows(self) -> Iterator[TableRow]:
        """The data rows in file order; each has as many cells as the header, else DatasetError."""
        for k, (line, text) in enumerate(self.body):
            cells = next(csv.reader([text]))
            if len(cells) != len(self.header):
                raise DatasetError(f"expected {len(self.header)} cells, got {len(cells)}", row=k + 1, line=line)
            yield TableRow(k + 1, line, {name: cell.strip() for name, cell in zip(self.header, cells)})

    def values(self, columns: Sequence[str], *, integer: Sequence[str] = (),
               positive: Sequence[str] = ()) -> np.ndarray:
        """The numbers of ``columns`` in every row, shape (N, len(columns)); N >= 1, else DatasetError.

        ``integer`` and ``positive`` as for :meth:`TableRow.numbers`.
        """
        values = [row.numbers(columns, integer=integer, positive=positive) for row in self.rows()]
        if not values:
            raise DatasetError("the file has a header but no rows")
        return np.array(values).reshape(len(values), len(columns))

    @property
    def lines(self) -> np.ndarray:
        """File line of each data row, shape (N,) int."""
        return np.array([line for line, _ in self.body], dtype=int)


def read_number_table(text: str) -> NumberTable:
    """Split CSV text into its header and data lines (blank and ``#`` lines skipped).

    Raises
    ------
    DatasetError
        If the text holds no header.
    """
    lines = [(i + 1, s) for i, s in enumerate(text.splitlines()) if s.strip() and not s.lstrip().startswith("#")]
    if not lines:
        raise DatasetError("the file is empty")
    header = [h.strip() for h in next(csv.reader([lines[0][1]]))]
    return NumberTable(header, lines[0][0], lines[1:])
