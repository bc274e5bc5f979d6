"""The convergence latch: a servo that converged (or stalled) holds still until disturbed."""

from __future__ import annotations

from .status import HoldReason, Holding, Mode


class ConvergenceLatch:
    """
    controller.stop_on_convergence.

    Latches the law's `converged` (or, short of it, `stalled`) and holds until the error grows past
    controller.resume_factor x the convergence threshold (the law's `disturbed`).
    """

    def __init__(self):
        self.converged = self.stalled = False

    def reset(self):
        self.converged = self.stalled = False

    @property
    def latched(self) -> bool:
        return self.converged or self.stalled

    def mode(self, started: bool) -> Mode:
        """Return the servo's mode: idle before a start, else running, converged or stalled."""
        if not started:
            return Mode.IDLE
        return Mode.CONVERGED if self.converged else Mode.STALLED if self.stalled else Mode.RUNNING

    def update(self, state, law, values: dict) -> Holding | None:
        """
        Latch the law's state (ControllerState) and return the hold it sets, or None.

        law: the control law, asked whether the error has grown enough to servo again (and then
        resumed).
        """
        if state.converged:
            self.converged = True
        elif state.stalled and not self.converged:
            self.stalled = True
        if self.latched and law.disturbed(values["controller.resume_factor"],
                                          stalled=not self.converged):
            self.reset()  # disturbed: servo again
            law.resume()
        if self.converged:
            return Holding(HoldReason.CONVERGED)
        if self.stalled:
            travel = values["controller.stall_travel"]
            return Holding(HoldReason.STALLED, f"moved controller.stall_travel = {travel} m and "
                           "the error did not fall 10 %")
        return None
