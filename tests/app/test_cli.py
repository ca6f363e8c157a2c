"""``armcal serve --demo`` queues every method on the simulated session; ``--help`` lists the commands."""
import argparse
import re
import subprocess
import sys

import httpx

from app.cli import build_service_parser
from calib_core.methods import algorithm_keys

from .conftest import API, REPO, Service


def test_help_lists_service_commands():
    out = subprocess.run([sys.executable, "-m", "app.cli", "--help"], cwd=REPO, capture_output=True,
                         text=True, check=True).stdout
    for command in ("calibrate", "serve", "worker", "db"):
        assert command in out


def test_serve_demo(tmp_path):
    svc = Service(tmp_path, "--demo")           # API only: the demo's jobs stay queued
    try:
        sessions = svc.client.get("/sessions").json()
        assert sessions["count"] == 1 and sessions["data"][0]["n_samples"] == 120
        jobs = svc.client.get("/jobs", params={"limit": 100}).json()
        assert sorted(j["algorithm"] for j in jobs["data"]) == sorted(algorithm_keys())
        assert {j["status"] for j in jobs["data"]} == {"queued"}
        assert httpx.get(svc.url + API + "/health").status_code == 200
    finally:
        svc.stop()
    again = Service(tmp_path, "--demo")         # a second start on the same data: nothing added
    try:
        assert again.client.get("/sessions").json()["count"] == 1
        assert again.client.get("/jobs", params={"limit": 100}).json()["count"] == len(algorithm_keys())
    finally:
        again.stop()


def _commands(sub, prefix="armcal"):
    """(command line, parser) of every subcommand, nested ones (db upgrade) too."""
    for name, parser in sub.choices.items():
        nested = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        yield f"{prefix} {name}", parser
        for action in nested:
            yield from _commands(action, f"{prefix} {name}")


def test_every_command_help_gives_its_defaults_and_an_example():
    _, sub = build_service_parser()
    commands = dict(_commands(sub))
    assert {"armcal calibrate", "armcal plan", "armcal compensate", "armcal serve", "armcal db upgrade"} <= set(commands)
    for line, parser in commands.items():
        text = parser.format_help()
        assert re.search(rf"^example:\n  (\S+=\S+ )*{line}\b", text, re.M), f"{line}: no example\n{text}"
        for action in parser._actions:
            shown = action.default is not None and action.default is not False and action.default is not argparse.SUPPRESS
            if not shown or not (action.option_strings or action.nargs == "?"):
                continue
            name = action.option_strings[0] if action.option_strings else action.dest
            block = re.search(rf"^  {re.escape(name)}\b.*?(?=^  \S|^\S|\Z)", text, re.M | re.S)
            assert block and "default" in block.group(0), f"{line} {name}: default {action.default!r} not in\n{text}"
