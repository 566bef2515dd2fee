"""The ``voidfabric`` command line: one entry point, subcommands.

Each subcommand lives in its own module of this package and is imported only
when it is invoked, so that ``voidfabric --help`` stays fast. User errors
(:class:`voidfabric.errors.VoidfabricError`) print one line and exit with
status 2; click's own usage errors also exit with 2.
"""

from __future__ import annotations

import errno
import importlib
import importlib.util
import sys
import warnings

import click

from .._version import __version__
from ..errors import VoidfabricError

# command name -> (module, attribute, one-line help)
COMMANDS: dict[str, tuple[str, str, str]] = {
    "describe": ("voidfabric.cli.describe", "describe", "Particle-void descriptors of a packing."),
    "trajectory": ("voidfabric.cli.describe", "trajectory",
                   "Describe every frame of a trajectory into a series file."),
    "plot-cells": ("voidfabric.cli.describe", "plot_cells", "Draw the tessellated packing."),
    "plot-rtheta": ("voidfabric.cli.describe", "plot_rtheta", "Draw r(theta) of one cell."),
    "run": ("voidfabric.cli.runcmd", "run", "Run an undrained cyclic simple shear test."),
    "resume": ("voidfabric.cli.runcmd", "resume", "Continue a stopped or killed run."),
    "export-vtk": ("voidfabric.cli.vtkcmd", "export_vtk",
                   "Particles, power cells and cell outline for ParaView (file or run)."),
    "report": ("voidfabric.cli.reportcmd", "report", "Events, fits, figures and report of a run."),
    "compare": ("voidfabric.cli.reportcmd", "compare", "Multi-run figures and a table."),
    "sweep": ("voidfabric.cli.sweepcmd", "sweep", "Run many cases on Dask (default: the nine)."),
    "study": ("voidfabric.cli.studycmd", "study", "The nine cases, then the report across them."),
}


class LazyGroup(click.Group):
    """A click group whose subcommands are imported on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        names = []
        for name, (mod, _attr, _help) in COMMANDS.items():
            if importlib.util.find_spec(mod) is not None:
                names.append(name)
        return names

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in COMMANDS:
            return None
        mod, attr, _help = COMMANDS[cmd_name]
        try:
            module = importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name == mod:
                return None
            raise
        return getattr(module, attr)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, COMMANDS[name][2]) for name in self.list_commands(ctx)]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="voidfabric")
def cli() -> None:
    """voidfabric: DEM of undrained cyclic simple shear and particle-void fabric analysis."""


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status (0 ok, 2 user error, 130 interrupted)."""
    _quiet_third_party_warnings()
    try:
        # with standalone_mode=False click returns a command's Exit code instead of exiting
        code = cli.main(args=argv, prog_name="voidfabric", standalone_mode=False)
    except VoidfabricError as exc:
        click.echo(f"voidfabric: error: {exc}", err=True)
        return 2
    except click.exceptions.Abort:
        click.echo("voidfabric: interrupted", err=True)
        return 130
    except click.ClickException as exc:
        exc.show()
        return 2
    except click.exceptions.Exit as exc:
        return int(exc.exit_code)
    except FileNotFoundError as exc:
        click.echo(f"voidfabric: error: {exc.filename}: no such file", err=True)
        return 2
    except OSError as exc:  # a file that cannot be written or read (permission, full disk)
        if exc.filename is None and exc.errno not in _IO_ERRNOS:
            raise
        from ..io.datafile import os_error_reason

        where = exc.filename if exc.filename is not None else "a file"
        click.echo(f"voidfabric: error: {where}: {os_error_reason(exc)}", err=True)
        return 2
    return code if isinstance(code, int) else 0


def _quiet_third_party_warnings() -> None:
    """Warnings raised inside other packages (numba, matplotlib, dask, PyTables, ...) are
    theirs to fix, not the user's to read: the command line hides them, and keeps voidfabric's
    own (low precision of an input file, an unconverged density search). A user who sets
    ``-W`` or ``PYTHONWARNINGS`` keeps control."""
    if sys.warnoptions:
        return
    warnings.filterwarnings("ignore")
    warnings.filterwarnings("default", module=r"voidfabric(\.|$)")


# errno values that mean "the environment refused the I/O", not a bug
_IO_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EPERM, errno.EROFS, errno.EIO)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
