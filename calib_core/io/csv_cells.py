"""The cells of a CSV data file: its delimiter, header, data rows and numbers.

Shared by the three CSV layouts (one row per pose, one row per target, one row per 6-DoF pose).
The delimiter is ``,``, or ``;`` or a tab when the header uses it more often than ``,``, or runs
of spaces when the header has none of the three; column names are case-insensitive; cells may be
surrounded by whitespace. Errors raise :class:`~calib_core.io.errors.DatasetError` naming the data
row (header not counted), the file line and the column.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass

from calib_core.io.errors import DatasetError
from calib_core.io.source import content_lines, load_text
from calib_core.io.values import finite, names_text, short, split_value

DELIMITERS = (",", ";", "\t")
DELIMITER_NAMES = {",": "commas", ";": "semicolons", "\t": "tabs", None: "spaces"}


@dataclass(frozen=True)
class CsvTable:
    """A CSV file cut into its header and its data lines.

    Attributes
    ----------
    header_line : int
        1-based file line of the header.
    delimiter : str or None
        ``,``, ``;``, tab, or None for runs of spaces.
    names : list of str
        The header's cells, whitespace-stripped, as written.
    body : list of (int, str)
        ``(file line, text)`` of each data line (blank and ``#`` comment lines dropped).
    """

    header_line: int
    delimiter: str | None
    names: list
    body: list

    def lowered(self) -> set:
        """The header's cells in lower case."""
        return {name.lower() for name in self.names}


def csv_table(source) -> CsvTable:
    """Cut the content of ``source`` (as for :func:`~calib_core.io.source.load_text`) into a table.

    Raises
    ------
    DatasetError
        If the file is empty or the header line cannot be parsed.
    """
    lines = content_lines(load_text(source))
    if not lines:
        raise DatasetError("empty file: no header and no data rows")
    header_line, header = lines[0]
    delimiter = header_delimiter(header)
    return CsvTable(header_line, delimiter, csv_cells(header, delimiter, {"line": header_line}), lines[1:])


def header_delimiter(header):
    """The delimiter of a header line: ``,``, ``;`` or tab, whichever it holds most (``,`` on a
    tie), or None (runs of spaces) when it holds none of them but several words."""
    delimiter = max(DELIMITERS, key=header.count)
    if not header.count(delimiter) and len(header.split()) > 1:
        return None
    return delimiter


def csv_cells(text, delimiter, where):
    """Return the whitespace-stripped cells of one CSV line (``delimiter`` None: runs of spaces)."""
    if delimiter is None:
        return text.split()
    try:
        cells = next(csv.reader([text], delimiter=delimiter, strict=True))
    except csv.Error as exc:
        raise DatasetError(f"cannot parse the line as CSV: {exc}", **where) from None
    return [cell.strip() for cell in cells]


def header_columns(table, known, expected):
    """Return ``{column: cell index}`` of the header, each cell mapped through ``known``.

    Parameters
    ----------
    table : CsvTable
    known : dict
        Lower-case cell text -> column name.
    expected : str
        What the header should hold, e.g. ``"expected q1..q6 (n_joints=6), then ..."``.

    Raises
    ------
    DatasetError
        If the header holds only numbers, an empty cell, an unknown or a repeated column.
    """
    names, line = table.names, table.header_line
    if all(is_number(name) for name in names):
        raise DatasetError(f"no header: the first line holds numbers; {expected}", line=line)
    columns, unknown = {}, []
    for index, cell in enumerate(names):
        if not cell:
            raise DatasetError(f"header cell {index + 1} is empty; {expected}", line=line)
        name = known.get(cell.lower())
        if name is None:
            unknown.append(cell)
        elif name in columns:
            raise DatasetError(f"duplicate column {name!r}", line=line, column=name)
        else:
            columns[name] = index
    if unknown:
        other = sorted({DELIMITER_NAMES[d] for d in (*DELIMITERS, None) if d != table.delimiter
                        and any((d or " ") in cell for cell in unknown)})
        hint = (f"; the header was split at {DELIMITER_NAMES[table.delimiter]}, but the cells hold "
                f"{' and '.join(other)}: use one delimiter (commas, semicolons, tabs or spaces) throughout"
                ) if other else ""
        raise DatasetError(f"unknown column(s) {names_text(unknown)}; {expected}{hint}", line=line)
    return columns


def joint_columns(n_joints):
    """``['q1', ..., 'q{n_joints}']``."""
    return [f"q{j}" for j in range(1, n_joints + 1)]


def require_columns(columns, wanted, line, note=""):
    """Raise DatasetError naming the columns of ``wanted`` missing from ``columns``."""
    missing = [name for name in wanted if name not in columns]
    if missing:
        raise DatasetError(f"missing column(s) {names_text(missing)}{note}", line=line)


def data_rows(table):
    """Yield ``(row, line, cells)`` per data line, row 1-based (header not counted).

    Raises
    ------
    DatasetError
        If there is no data line, or a line has another number of cells than the header.
    """
    if not table.body:
        raise DatasetError("no data rows after the header", line=table.header_line)
    for row, (line, text) in enumerate(table.body, start=1):
        cells = csv_cells(text, table.delimiter, {"row": row, "line": line})
        if len(cells) != len(table.names):
            raise DatasetError(
                f"expected {len(table.names)} cells separated by {DELIMITER_NAMES[table.delimiter]} "
                f"(as in the header), got {len(cells)}", row=row, line=line
            )
        yield row, line, cells


def row_numbers(cells, columns, names, where):
    """The finite floats of the cells of columns ``names`` (``where``: row and line)."""
    return [csv_number(cells[columns[name]], {**where, "column": name}) for name in names]


def row_split(cells, columns, where):
    """The row's split, ``'train'`` or ``'test'``."""
    return split_value(cells[columns["split"]], {**where, "column": "split"})


def check_some_train(split):
    """Raise DatasetError when a split column has no 'train' row."""
    if "train" not in split:
        raise DatasetError("no row has split 'train'; at least one training row is needed", column="split")


def csv_number(cell, where):
    """Return the float in ``cell``; raise DatasetError if it is not a finite number."""
    try:
        number = float(cell)
    except ValueError:
        raise DatasetError(f"not a number: {short(cell)}", **where) from None
    return finite(number, cell, where)


def is_number(text):
    """Return True if ``float(text)`` succeeds."""
    try:
        float(text)
    except ValueError:
        return False
    return True
