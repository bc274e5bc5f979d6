"""`modal-servo`: every command of the package, each from its module in modal_servo/tools."""

from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = (  # command -> its module in modal_servo.tools (add_arguments, run, HELP)
    ("demo", "demo"),
    ("run", "run"),
    ("study", "study"),
    ("sweep", "sweep"),
    ("conditioning", "conditioning"),
    ("interface", "interface_doc"),
    ("graph", "graph"),
    ("bench", "bench"),
    ("soak", "soak"),
    ("replay", "replay"),
    ("report", "report"),
)


def build_parser() -> argparse.ArgumentParser:
    """Return the parser: every command's arguments from its tool module, then --params, --set."""
    from .tools.support.console import add_servo_arguments

    parser = argparse.ArgumentParser(prog="modal-servo", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    for command, module in COMMANDS:
        tool = importlib.import_module(f".tools.{module}", __package__)
        sp = sub.add_parser(command, help=tool.HELP)
        tool.add_arguments(sp)
        if getattr(tool, "SERVO_PARAMETERS", True):
            add_servo_arguments(sp)
        sp.set_defaults(run=tool.run)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (ValueError, FileNotFoundError) as exc:
        print(f"modal-servo {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
