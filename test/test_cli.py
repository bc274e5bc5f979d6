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


SERVO_COMMANDS = [  # every command that runs a servo: it takes --params and --set
    ["run"], ["study"], ["sweep"], ["demo"], ["conditioning"], ["graph"], ["bench"], ["soak"],
    ["replay", "some_bag"],
]


def test_every_command_but_the_reference_figures_and_tables_takes_servo_parameters():
    assert sorted(c[0] for c in SERVO_COMMANDS) == sorted(
        set(commands()) - {"interface", "report", "compare"}
    )


@pytest.mark.parametrize("command", SERVO_COMMANDS, ids=lambda c: c[0])
def test_servo_commands_read_a_params_file_then_set(command, tmp_path):
    from modal_servo.tools.support.console import servo_overrides

    params = tmp_path / "servo.yaml"
    params.write_text(
        "modal_servo:\n  ros__parameters:\n    controller: {k_s: 0.7, rotation: true}\n"
    )
    args = build_parser().parse_args(
        [*command, "--params", str(params), "--set", "controller.k_s=0.2"]
    )
    assert servo_overrides(args) == {"controller.k_s": 0.2, "controller.rotation": True}


def test_a_command_line_imports_only_its_own_tool():
    """`modal-servo --help` loads no tool module; `modal-servo run ...` only tools.run."""
    import subprocess
    import sys

    probe = (
        "import sys; from modal_servo.cli import build_parser; p = build_parser({argv}); "
        "{parse}; print(sorted(m for m in sys.modules if m.startswith('modal_servo.tools.') "
        "and m.count('.') == 2))"
    )
    none = subprocess.run([sys.executable, "-c", probe.format(argv="['--help']", parse="pass")],
                          capture_output=True, text=True, check=True)
    assert none.stdout.strip() == "['modal_servo.tools.support']"
    run = subprocess.run(
        [sys.executable, "-c", probe.format(
            argv="['run', '--scenario', 'sheet_roll']",
            parse="a = p.parse_args(['run', '--scenario', 'sheet_roll']); assert a.run",
        )],
        capture_output=True, text=True, check=True,
    )
    assert run.stdout.strip() == "['modal_servo.tools.run', 'modal_servo.tools.support']"


@pytest.mark.parametrize("command", SERVO_COMMANDS, ids=lambda c: c[0])
def test_the_chosen_command_alone_parses_as_with_every_command(command):
    argv = [*command, "--set", "controller.k_s=0.2"]
    alone = vars(build_parser(argv).parse_args(argv))
    every = vars(build_parser().parse_args(argv))
    assert alone == every
