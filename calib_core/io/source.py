"""The text of a data source: a path, bytes, text content or a readable file object."""

from __future__ import annotations

import io
import os
from pathlib import Path

from calib_core.io.errors import DatasetError

NOT_CSV_OR_JSON = "not a CSV or JSON file"


def as_path(source):
    """Return ``source`` as a Path if it names a file: a path object, or a str without newline."""
    if isinstance(source, os.PathLike):
        return Path(source)
    if isinstance(source, str) and "\n" not in source and "\r" not in source:
        return Path(source)
    return None


def load_text(source):
    """Return the text of ``source``: a path, bytes, text content or a readable file object.

    Raises
    ------
    DatasetError
        If the content is binary (holds NUL) or not UTF-8.
    TypeError
        If ``source`` is of none of these kinds.
    """
    path = as_path(source)
    if path is not None:
        content = path.read_bytes()
    elif isinstance(source, (str, bytes, bytearray)):
        content = source
    elif hasattr(source, "read"):
        content = source.read()
    else:
        raise TypeError(f"source must be a path, bytes, text or a file object, got {type(source).__name__}")
    if isinstance(content, (bytes, bytearray)):
        try:
            content = bytes(content).decode("utf-8")
        except UnicodeDecodeError:
            raise DatasetError(f"{NOT_CSV_OR_JSON}: the content is binary or not UTF-8 text") from None
    if "\x00" in content:
        raise DatasetError(f"{NOT_CSV_OR_JSON}: the content is binary or not UTF-8 text")
    return content.removeprefix("\ufeff")


def content_lines(text):
    """Return ``[(line_number, line), ...]`` without blank lines and '#' comment lines."""
    lines = (line.rstrip("\n") for line in io.StringIO(text, newline=None))
    return [
        (number, line)
        for number, line in enumerate(lines, start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
