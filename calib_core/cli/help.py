"""Help of the ``armcal`` subcommands: every option's default, and one example per command.

``CommandParser`` is the subparsers' parser class (``add_subparsers(parser_class=CommandParser)``):
an option without help text gets ``default: ...`` as its help, one with help gets ``(default:
...)`` appended unless its text already speaks of the default, and the command's example from
``EXAMPLES`` (or the ``epilog`` given to ``add_parser``) ends the help.
"""
from __future__ import annotations

import argparse

EXAMPLES = {
    "calibrate": "armcal calibrate session.csv --robot irb120_mdh --tool 0,0,118 --algorithm phys "
                 "--save-model model.json",
    "simulate": "armcal simulate --preset laser-tracker --seed 1 --out .",
    "benchmark": "armcal benchmark --preset paper --methods lm,phys,em --seeds 5",
    "plan": "armcal plan --measurement cable --anchor 350,-450,50 --tool 0,0,118 --n 40 --out poses.csv",
    "robots": "armcal robots",
    "export": "armcal export model.json --format urdf --out arm.urdf",
    "predict": "armcal predict model.json poses.csv",
    "compensate": "armcal compensate model.json targets.csv --out commands.csv",
    "validate": "armcal validate model.json next-session.csv",
    "program": "armcal program poses.csv --format rapid --out Campaign.mod",
    "filter": "armcal filter model.json Cell.mod --out Cell-filtered.mod",
    "iso9283": "armcal iso9283 plan --robot irb120 --out iso.csv --program rapid",
}

NESTED_EXAMPLES = {
    "iso9283 plan": "armcal iso9283 plan --robot irb120 --out iso.csv --program rapid",
    "iso9283 report": "armcal iso9283 report iso-measured.csv --model model.json --html iso.html",
}

ROBOT_HELP = ("robot model: a shipped one ({}) or a model file; irb120 is standard DH, irb120_mdh "
              "modified DH with Hayati's beta on the parallel joints 2-3, the better choice for "
              "laser-tracker data of an IRB120 (real data, test RMSE: lm 0.541 -> 0.537 mm, phys "
              "0.450 -> 0.444 mm; README, Accuracy)")


def example(command_line: str) -> str:
    """An ``epilog`` showing one command line."""
    return f"example:\n  {command_line}"


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the epilog's lines; adds an option's default to its help (not None, False or a
    default the text already names)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text.lower() or not _shows_default(action.default, action.option_strings, action.nargs):
            return text
        return f"{text} (default: %(default)s)"


def _shows_default(default, option_strings, nargs) -> bool:
    """A default worth printing: not None, False or suppressed, of an option or an optional positional."""
    return (default is not None and default is not False and default is not argparse.SUPPRESS
            and (bool(option_strings) or nargs in ("?", "*")))


class CommandParser(argparse.ArgumentParser):
    """A subcommand's parser: its options' defaults in its help, its example as the epilog."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        name = (kwargs.get("prog") or "").split()[-1:]
        if kwargs.get("epilog") is None and name and name[0] in EXAMPLES:
            kwargs["epilog"] = example(EXAMPLES[name[0]])
        super().__init__(*args, **kwargs)

    def add_argument(self, *args, **kwargs):
        options = [a for a in args if str(a).startswith("-")]
        if kwargs.get("help") is None and _shows_default(kwargs.get("default"), options, kwargs.get("nargs")):
            kwargs["help"] = "default: %(default)s"
        return super().add_argument(*args, **kwargs)
