"""The `croptrack` command line: one thin module per subcommand (parse, call, report)."""

from __future__ import annotations

import importlib
import os
import sys
from typing import Annotated

import typer

from croptrack.cli._common import EXIT_TERMINATED, Group, interrupted_code, stop_on_sigterm

app = typer.Typer(
    cls=Group,
    name="croptrack",
    help="CropTrack: multiple-object tracking with re-identification for agricultural video.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain help: Rich's help renderer alone costs ~0.3 s at start-up
)


@app.callback()
def _options(
    debug: Annotated[
        bool, typer.Option("--debug", help="Show the traceback of an error (CROPTRACK_DEBUG=1).")
    ] = False,
) -> None:
    """Options of every command: --debug sets CROPTRACK_DEBUG, read by the error wrapper."""
    if debug:
        os.environ["CROPTRACK_DEBUG"] = "1"


# Each module defines `register(app)`; the order here is the order in `--help`.
_COMMAND_MODULES = (
    "demo",
    "track",
    "count",
    "batch",
    "tune",
    "synth",
    "perturb",
    "convert",
    "eval",
    "report",
    "experiment",
)

for _name in _COMMAND_MODULES:
    importlib.import_module(f"croptrack.cli.{_name}").register(app)


def main() -> None:
    """Entry point of the `croptrack` script. SIGTERM stops a command as Ctrl-C does (outputs
    kept, marked interrupted) and exits with 143, also where a command has no stop message."""
    stop_on_sigterm()
    try:
        app(prog_name="croptrack", args=sys.argv[1:])
    except SystemExit as exc:
        if exc.code not in (0, None) and interrupted_code() == EXIT_TERMINATED:
            raise SystemExit(EXIT_TERMINATED) from None
        raise
