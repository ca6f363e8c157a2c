"""Measurement data in and out, one module per job: the container (``dataset``), its errors
(``errors``), the CSV and JSON readers (``csv_reader``, ``json_reader``, either by ``read`` with
``sniff``), the CSV writer (``writer``), the split into training and test rows (``split``), the
checks a data set must pass (``checks``), the tables of numbers of the robot-side commands
(``table``) and the laser-tracker folder format (``lasertracker``). Import from the module."""
