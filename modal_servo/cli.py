"""`modal-servo`: every command of the package, each from its module in modal_servo/tools."""

from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = (  # command, its module in modal_servo.tools (add_arguments, run), its help
    ("demo", "demo", "closed-loop demo over DDS: sim_cell + servo_node + bag_recorder"),
    ("run", "run", "closed loop in the core (no DDS) on a simulated scenario"),
    ("study", "study", "the paper's simulation studies (Section 6) as a table"),
    ("sweep", "sweep", "the shipped defaults on randomized simulated cells (object, camera, "
     "point stream, latency, robot lag): success rate, runaways, tail CD"),
    ("compare", "compare", "sweep results side by side as a Markdown table (an ablation)"),
    ("conditioning", "conditioning", "simulation: how well the features see the goal and how "
     "fast the paper's law converges along each grasp motion"),
    ("interface", "interface_doc",
     "servo_node's topics, services and parameters as Markdown (docs/interface.md)"),
    ("graph", "graph", "build (or load) a modal graph and print its summary"),
    ("bench", "bench", "per-stage latency benchmark"),
    ("soak", "soak", "the demo stack for many minutes, the scenario looping (benchmark)"),
    ("replay", "replay", "run the servo core offline over a bag"),
    ("report", "report", "the paper's figures for a recorded run"),
)


def build_parser(argv: list | None = None) -> argparse.ArgumentParser:
    """
    Return the parser: every command with its help, then --params and --set where it runs a servo.

    Only the command argv names (its first word) has its module imported and its arguments
    added, so that `modal-servo --help` and each command start without loading the others
    (demo, bench and report each take 0.7-1 s to import); argv None: every command's.
    """
    from .tools.support.console import add_servo_arguments

    chosen = None if argv is None else argv[:1]
    parser = argparse.ArgumentParser(prog="modal-servo", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    for command, module, help_text in COMMANDS:
        sp = sub.add_parser(command, help=help_text)
        if chosen is not None and chosen != [command]:
            continue
        tool = importlib.import_module(f".tools.{module}", __package__)
        tool.add_arguments(sp)
        if getattr(tool, "SERVO_PARAMETERS", True):
            add_servo_arguments(sp)
        sp.set_defaults(run=tool.run)
    return parser


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(argv).parse_args(argv)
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
