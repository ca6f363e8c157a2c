"""The ``armcal`` command line: one module per command group."""
