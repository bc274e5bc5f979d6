"""ServoConfig: the checked parameter values and the typed groups the model and the laws take."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..control.controller import ControllerGains, LoopCalibration
from ..control.gate import GateParams
from ..control.local_jacobian import LocalJacobianParams
from ..model.features import PropagationParams
from ..model.graph import GraphSpec
from ..params import DEFAULTS, ConfigError, flatten, validate


@dataclass
class ServoConfig:
    graph: GraphSpec = field(default_factory=GraphSpec)
    stiffness_scale: str = DEFAULTS["graph.stiffness_scale"]
    pose_mode: str = DEFAULTS["graph.pose_mode"]
    propagation: PropagationParams = field(default_factory=PropagationParams)
    gains: ControllerGains = field(default_factory=ControllerGains)
    values: dict = field(default_factory=lambda: validate({}))
    gate: GateParams = field(default_factory=GateParams)
    local_jacobian: LocalJacobianParams = field(default_factory=LocalJacobianParams)
    calibration: LoopCalibration | None = field(
        default_factory=LoopCalibration
    )  # None unless law calibrated

    @property
    def rate_hz(self) -> float:
        return self.values["controller.rate_hz"]

    @classmethod
    def from_values(cls, values: dict | None = None) -> "ServoConfig":
        v = validate(flatten(values or {}))
        mode_indices = [i for i in v["graph.mode_indices"] if i > 0] or None
        try:
            graph = GraphSpec(
                size=tuple(v["graph.size"]),
                squareness=tuple(v["graph.squareness"]),
                node_count=v["graph.node_count"],
                young_modulus=v["graph.young_modulus"],
                poisson_ratio=v["graph.poisson_ratio"],
                mass=v["graph.mass"],
                num_modes=v["graph.num_modes"],
                mode_indices=tuple(mode_indices) if mode_indices else None,
            )
            prop = PropagationParams(
                c=v["propagation.c"],
                r_s_initial=v["propagation.r_s_initial"],
                r_s_running=v["propagation.r_s_running"],
                normalize=v["features.normalize"],
                camera_facing=v["features.camera_facing"],
                factored=v["features.factored"],
                outlier_radius=v["features.outlier_radius"],
            )
            gains = ControllerGains(
                k_s=v["controller.k_s"],
                k=v["controller.k"],
                k_d=v["controller.k_d"],
                gamma=v["controller.gamma"],
                theta_min=v["controller.theta_min"],
                theta_max=v["controller.theta_max"],
            )
        except ValueError as exc:
            raise ConfigError(str(exc)) from exc
        gate = GateParams(
            enabled=v["gate.enabled"],
            count_jump=v["gate.count_jump"],
            count_sigma=v["gate.count_sigma"],
            innovation=v["gate.innovation"],
            extent_margin=v["gate.extent_margin"],
            extent_fraction=v["gate.extent_fraction"],
            settle_ticks=v["gate.settle_ticks"],
            max_hold=v["gate.max_hold"],
        )
        local = LocalJacobianParams(
            **{
                name.split(".", 1)[1]: value
                for name, value in v.items()
                if name.startswith("local_jacobian.")
            }
        )
        calibration = None
        if v["controller.law"] == "calibrated":
            calibration = LoopCalibration(
                time_constant=v["controller.time_constant"],
                noise_threshold=v["controller.noise_threshold"],
                converge_noise=v["controller.converge_noise"],
                region_time_constant=v["controller.region_time_constant"],
                modal_term=v["controller.modal_term"],
                stall_travel=v["controller.stall_travel"],
                residual_guard=v["controller.residual_guard"],
                rotation_time_constant=v["controller.rotation_time_constant"],
                turn_share=v["controller.turn_share"],
                adaptation=v["controller.adaptation"],
            )
        return cls(
            graph,
            v["graph.stiffness_scale"],
            v["graph.pose_mode"],
            prop,
            gains,
            v,
            gate,
            local,
            calibration,
        )
