"""Measurement data in and out: the :class:`~calib_core.io.dataset.Dataset` container, its CSV
and JSON readers and CSV writer, the split into training and test rows, the checks a data set must
pass, and the laser-tracker folder format. One module per job; import from the module."""
