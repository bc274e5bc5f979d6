"""`modal-servo`: every command's help prints (argparse formats each help string)."""

import contextlib
import io

import pytest

from modal_servo.cli import build_parser


def commands() -> list:
    """Return the names of every `modal-servo` subcommand."""
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return sorted(sub.choices)


@pytest.mark.parametrize("command", commands())
def test_every_command_prints_its_help(command):
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as done:
        build_parser().parse_args([command, "--help"])
    assert done.value.code == 0
    assert out.getvalue().startswith(f"usage: modal-servo {command}")
