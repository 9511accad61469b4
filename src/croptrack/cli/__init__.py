"""The `croptrack` command line: one thin module per subcommand (parse, call, report)."""

from __future__ import annotations

import importlib
import sys

import typer

app = typer.Typer(
    name="croptrack",
    help="CropTrack: multiple-object tracking with re-identification for agricultural video.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

# Each module defines `register(app)`; the order here is the order in `--help`.
_COMMAND_MODULES = ("demo", "synth", "perturb", "convert", "eval")

for _name in _COMMAND_MODULES:
    importlib.import_module(f"croptrack.cli.{_name}").register(app)


def main() -> None:
    """Entry point of the `croptrack` script."""
    app(prog_name="croptrack", args=sys.argv[1:])
