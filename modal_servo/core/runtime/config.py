"""ServoConfig: the checked parameter values and the typed groups the model and the laws take."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

from ..control.controller import ControllerGains, LoopCalibration
from ..control.gate import GateParams
from ..control.local_jacobian import LocalJacobianParams
from ..control.position_features import PositionFeatureParams
from ..model.features import PropagationParams
from ..model.graph import GraphSpec
from ..params import ConfigError, flatten, validate
from .safety import SafetyParams


@dataclass
class ServoConfig:
    graph: GraphSpec = field(default_factory=GraphSpec)
    propagation: PropagationParams = field(default_factory=PropagationParams)
    gains: ControllerGains = field(default_factory=ControllerGains)
    values: dict = field(default_factory=lambda: validate({}))
    gate: GateParams = field(default_factory=GateParams)
    local_jacobian: LocalJacobianParams = field(default_factory=LocalJacobianParams)
    calibration: LoopCalibration | None = field(
        default_factory=LoopCalibration
    )  # None unless controller.law is noise_floor
    safety: SafetyParams = field(default_factory=SafetyParams)
    positions: PositionFeatureParams = field(default_factory=PositionFeatureParams)

    @property
    def rate_hz(self) -> float:
        return self.values["controller.rate_hz"]

    @property
    def stiffness_scale(self) -> str:
        """graph.stiffness_scale: 'normalized' (lambda_7 = 1) or 'paper' (raw)."""
        return self.values["graph.stiffness_scale"]

    @property
    def pose_mode(self) -> str:
        """graph.pose_mode: the graph pose at t0, 'moments' or 'end_effector'."""
        return self.values["graph.pose_mode"]

    @classmethod
    def from_values(cls, values: dict | None = None) -> "ServoConfig":
        """Check flat or nested parameter values and build the typed groups from them."""
        v = validate(flatten(values or {}))
        mode_indices = tuple(i for i in v["graph.mode_indices"] if i > 0) or None
        try:
            graph = GraphSpec(**group(GraphSpec, v, "graph", size=tuple(v["graph.size"]),
                                      squareness=tuple(v["graph.squareness"]),
                                      mode_indices=mode_indices))
            propagation = PropagationParams(**group(PropagationParams, v, "propagation",
                                                    "features"))
            gains = ControllerGains(**group(ControllerGains, v, "controller"))
        except ValueError as exc:
            raise ConfigError(str(exc)) from exc
        calibration = None
        if v["controller.law"] == "noise_floor":
            calibration = LoopCalibration(**group(LoopCalibration, v, "controller"))
        return cls(
            graph,
            propagation,
            gains,
            v,
            GateParams(**group(GateParams, v, "gate")),
            LocalJacobianParams(**group(LocalJacobianParams, v, "local_jacobian")),
            calibration,
            SafetyParams(**group(SafetyParams, v, "safety",
                                 workspace_min=tuple(v["safety.workspace_min"]),
                                 workspace_max=tuple(v["safety.workspace_max"]))),
            PositionFeatureParams(**group(PositionFeatureParams, v, "controller")),
        )


def group(typed, values: dict, *prefixes: str, **given) -> dict:
    """
    Return the fields of the dataclass `typed` that are parameters, from checked `values`.

    A field named f takes the parameter <prefix>.f of the first prefix that has it; fields of no
    parameter keep their dataclass default; `given` fields are taken as they are.
    """
    out = dict(given)
    for f in fields(typed):
        name = next((f"{p}.{f.name}" for p in prefixes if f"{p}.{f.name}" in values), None)
        if f.name not in out and name is not None:
            out[f.name] = values[name]
    return out
