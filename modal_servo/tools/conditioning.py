"""`modal-servo conditioning`: how well the features see a scenario's goal (simulation)."""

from __future__ import annotations

from .run import DEFAULT_SCENARIO
from .support.console import Progress, servo_overrides, write_json


def add_arguments(parser):
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO)
    parser.add_argument("--json")


def run(args) -> int:
    import numpy as np

    from ..sim.cells.jacobian import measure_conditioning
    from ..sim.cells.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    bar = Progress(f"{scenario.name} conditioning")
    result = measure_conditioning(scenario, servo_overrides(args), progress=bar)
    bar.done()
    ev = result.loop_eigenvalues
    print(
        f"{scenario.name}: feature Jacobian at the goal, {result.jacobian.shape[0]} features x "
        f"{result.jacobian.shape[1]} grasp coordinates"
    )
    print(
        f"  seen per cm of grasp motion, in frames' noise (weakest last): "
        f"{np.array2string(result.snr_per_cm, precision=2)}"
    )
    print(
        "  weakest motion (per grasp point, base frame): "
        f"{np.array2string(result.weakest_motion, precision=2)}"
    )
    print(
        f"  closed-loop rates of the paper's law, real part / largest |eigenvalue|: "
        f"{np.array2string(ev.real / np.abs(ev).max(), precision=4)}"
    )
    if ev.real.min() <= 0:
        print("  a rate <= 0: the law does not converge along that direction")
    write_json(args.json, result.summary())
    return 0
