"""``hiatrack``: the command group, logging and the error policy.

Subcommands are imported only when invoked (or listed by ``--help``), and
their modules import nothing heavy at module level, so ``hiatrack --help``
stays fast. A :class:`hiatrack.HiatrackError` prints ``error: <message>`` on
one line and exits with status 2; other exceptions are bugs and print a
traceback. ``--verbose`` shows the traceback of user errors too.
"""

from __future__ import annotations

import importlib
import logging
import shlex
import sys

import click

from hiatrack import __version__
from hiatrack.errors import HiatrackError

#: name -> (module, attribute, one-line help shown by ``hiatrack --help``)
COMMANDS = {
    "acquire-model": ("cli.acquire", "acquire_model", "Body model from a front and a side view."),
    "calibrate": ("cli.calibrate", "calibrate", "Calibrate a camera rig from board images."),
    "head-ekf": ("cli.head_ekf", "head_ekf", "Head motion and structure by EKF (ch. 5)."),
    "model": ("cli.model", "model", "Body-model utilities: default model, mesh export."),
    "recognize": ("cli.recognize", "recognize", "Recognize movements in pose tracks (DTW)."),
    "snake": ("cli.snake", "snake", "Find or track Hermite deformable contours (chapter 4)."),
    "synth": ("cli.synth", "synth", "Make synthetic captures and recordings with ground truth."),
    "track": ("cli.track", "track", "Track the 3-D pose of people in a multi-view recording."),
}

_state = {"verbose": 0}


class LazyGroup(click.Group):
    """A group whose subcommands are imported on first use."""

    def list_commands(self, ctx):
        return sorted(COMMANDS)

    def get_command(self, ctx, name):
        if name not in COMMANDS:
            return None
        module, attr, _ = COMMANDS[name]
        return getattr(importlib.import_module(module), attr)

    def format_commands(self, ctx, formatter):
        # Short help from the table above: listing commands imports nothing.
        rows = [(name, COMMANDS[name][2]) for name in self.list_commands(ctx)]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"],
                                              "max_content_width": 100})
@click.version_option(__version__, "--version", prog_name="hiatrack")
@click.option("-v", "--verbose", count=True,
              help="More messages (-vv for debugging); also show tracebacks of errors.")
@click.option("-q", "--quiet", is_flag=True, help="Only errors: no progress bars, no summaries.")
@click.pass_context
def cli(ctx, verbose, quiet):
    """hiatrack: markerless 3-D tracking of people seen by several calibrated
    cameras (after D. M. Gavrila, 1996).

    Every file it reads or writes is described in FORMATS.md; lengths are in
    millimetres and angles in degrees.
    """
    _state["verbose"] = verbose
    argv = _state.get("argv") or []
    level = logging.ERROR if quiet else (logging.DEBUG if verbose > 1 else
                                          logging.INFO if verbose else logging.WARNING)
    logging.basicConfig(level=level, format="%(levelname)s: %(message)s", stream=sys.stderr,
                        force=True)
    ctx.obj = {"verbose": verbose, "quiet": quiet, "progress": not quiet,
               "command": " ".join(shlex.quote(a) for a in ["hiatrack", *argv])}


def main(argv=None) -> int:
    """Console-script entry point; returns the exit status."""
    _state["argv"] = list(sys.argv[1:] if argv is None else argv)
    try:
        cli.main(args=argv, prog_name="hiatrack", standalone_mode=False)
    except HiatrackError as exc:
        if _state["verbose"]:
            import traceback

            traceback.print_exc()
        click.echo(f"error: {exc}", err=True)
        return exc.exit_code
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except click.ClickException as exc:
        exc.show()
        return exc.exit_code
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        return 1
    except KeyboardInterrupt:
        click.echo("interrupted", err=True)
        return 130
    return 0


def run() -> None:
    sys.exit(main())


if __name__ == "__main__":  # python -m cli.main
    run()
