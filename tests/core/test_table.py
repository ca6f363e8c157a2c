"""The one reader of the tables of numbers (poses, targets, campaigns, ISO 9283 measurements):
the same cell gives the same error, naming its row, line and column, whichever reader reads it."""

import re

import pytest

from calib_core.robot.campaign_program import read_campaign
from calib_core.use.compensate import read_table
from calib_core.io.errors import DatasetError
from calib_core.robot.iso9283 import read_measurements
from calib_core.models.robots import load_robot

ISO = "pose,cycle,x_c,y_c,z_c,x,y,z,q1,q2,q3,q4,q5,q6\n"
ROW = "1,1,0,0,0,0,0,0,0,0,0,0,0,0\n"


def readers():
    robot = load_robot("irb120")
    return [lambda t: read_table(t, 6, targets=False), lambda t: read_table(t, 6, targets=True),
            lambda t: read_campaign(t, robot), read_measurements]


@pytest.mark.parametrize("cell, message", [("abc", "expected a number, got 'abc'"),
                                           ("nan", "must be a finite number, got 'nan'"),
                                           ("-inf", "must be a finite number, got '-inf'")])
def test_a_bad_cell_reads_the_same_in_every_table(cell, message):
    text = "# a comment\n" + ISO + ROW + "\n" + ROW.replace("0,0,0,0,0,0\n", f"0,0,{cell},0,0,0\n")
    for read in readers():
        with pytest.raises(DatasetError, match=re.escape(f"row 2 (line 5), column 'q3': {message}")):
            read(text)


def test_the_shape_of_a_table_is_checked_alike():
    for read in readers():
        with pytest.raises(DatasetError, match="the file is empty"):
            read("\n# nothing\n")
        with pytest.raises(DatasetError, match="the file has a header but no rows"):
            read(ISO)
        with pytest.raises(DatasetError, match=re.escape("row 1 (line 2): expected 14 cells, got 13")):
            read(ISO + ROW[2:])
