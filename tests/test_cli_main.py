"""The top-level command line: version, help, unknown commands, error handling."""

import subprocess
import sys

from voidfabric import __version__
from voidfabric.cli import main


def test_version(capsys):
    assert main(["--version"]) == 0
    assert __version__ in capsys.readouterr().out


def test_help_lists_commands(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "Usage: voidfabric" in out
    import click

    from voidfabric.cli import cli

    available = cli.list_commands(click.Context(cli))
    for name in available:
        assert name in out


def test_unknown_command_is_usage_error(capsys):
    assert main(["no-such-command"]) == 2
    assert "No such command" in capsys.readouterr().err


def test_console_entry_point_runs():
    proc = subprocess.run(
        [sys.executable, "-m", "voidfabric.cli", "--version"], capture_output=True, text=True
    )
    assert proc.returncode == 0
    assert __version__ in proc.stdout
