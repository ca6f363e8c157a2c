"""Read a data set from CSV or JSON, the format told by the file name or the content."""

from __future__ import annotations

import io
from pathlib import Path

from calib_core.io.csv_reader import read_csv
from calib_core.io.dataset import Dataset
from calib_core.io.json_reader import read_json
from calib_core.io.sniff import sniff_format
from calib_core.io.source import as_path, load_text


def read_dataset(source, *, filename=None, **kw) -> Dataset:
    """Read a data set from CSV or JSON.

    The format follows the suffix (``.csv``, ``.json``) of ``filename`` or else of the source
    path; otherwise the content decides: JSON if its first non-space character is ``{`` or
    ``[``, CSV if its first line holds a ``,``, ``;`` or tab, or is a space-separated header
    (with ``q1``) or row of numbers. A CSV header then tells the layout (see
    :func:`read_csv`): a ``target`` column, several targets per pose; ``qw, qx, qy, qz`` or
    ``rx, ry, rz`` columns (or ``measurement='pose'``), 6-DoF poses; else one cable length or
    position per pose.

    Parameters
    ----------
    source : str, path-like, bytes or file object
        As for :func:`read_csv`.
    filename : str, optional
        Name of the file the content came from (e.g. an upload), used for its suffix.
    **kw
        Passed to :func:`read_csv` or :func:`read_json`.

    Returns
    -------
    Dataset

    Raises
    ------
    DatasetError
        If the content is neither CSV nor JSON, or is not valid.
    """
    path = as_path(source) if filename is None else Path(filename)
    suffix = "" if path is None else path.suffix.lower()
    text = load_text(source)
    kind = {".csv": "csv", ".json": "json"}.get(suffix) or sniff_format(text)
    reader = read_csv if kind == "csv" else read_json
    return reader(io.StringIO(text), **kw)
