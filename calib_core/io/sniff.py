"""Tell CSV from JSON by the content of a data file."""

from __future__ import annotations

from calib_core.io.csv_cells import DELIMITERS, is_number
from calib_core.io.errors import DatasetError
from calib_core.io.source import NOT_CSV_OR_JSON, content_lines


def sniff_format(text):
    """Return ``'json'`` or ``'csv'`` according to the content; raise DatasetError if neither.

    JSON if the first non-space character is ``{`` or ``[``; CSV if the first content line holds a
    ``,``, ``;`` or tab, or is a space-separated header (with ``q1``) or row of numbers.
    """
    if text.lstrip()[:1] in ("{", "["):
        return "json"
    lines = content_lines(text)
    if not lines or any(delimiter in lines[0][1] for delimiter in DELIMITERS) or _spaced_table(lines[0][1]):
        return "csv"
    raise DatasetError(
        f"{NOT_CSV_OR_JSON}: the first line has no ',', ';' or tab, is no space-separated header "
        "(q1 q2 ...) or row of numbers, and the content does not start with '{' or '['",
        line=lines[0][0],
    )


def _spaced_table(line):
    """True for a first line that is a space-separated header holding ``q1`` or a row of numbers."""
    words = line.split()
    return len(words) > 1 and ("q1" in (w.lower() for w in words) or all(is_number(w) for w in words))
