"""DatasetError: bad measurement data, with the row, line, column or JSON field where it was found."""

from __future__ import annotations


class DatasetError(ValueError):
    """Bad measurement data, with where it was found.

    ``str(err)`` is a complete message, e.g.
    ``"row 5 (line 6), column 'q3': not a number: 'abc'"``.

    Parameters
    ----------
    reason : str
        What is wrong, without the location.
    row : int or None
        1-based data row (the header is not counted; for JSON the sample number).
    line : int or None
        1-based line in the file.
    column : str or None
        Column name, e.g. ``'q3'``, ``'L'``, ``'split'``.
    field : str or None
        JSON path of the bad value, e.g. ``'samples[3].q[2]'``.
    """

    def __init__(self, reason, *, row=None, line=None, column=None, field=None):
        self.reason = reason
        self.row = row
        self.line = line
        self.column = column
        self.field = field
        where = _location(row, line, column, field)
        super().__init__(f"{where}: {reason}" if where else reason)


def _location(row, line, column, field):
    """Return ``"row 5 (line 6), column 'q3'"``-style text, empty when nothing is known."""
    parts = []
    if row is not None:
        parts.append(f"row {row}" + (f" (line {line})" if line is not None else ""))
    elif line is not None:
        parts.append(f"line {line}")
    if column is not None:
        parts.append(f"column {column!r}")
    if field is not None:
        parts.append(f"field {field}")
    return ", ".join(parts)
