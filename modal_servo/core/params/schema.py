"""
The servo's parameters: one table of name, default, range and description.

The ROS node declares them from it, the YAML files and the core loop are checked against it, and
every typed group (ControllerGains, GraphSpec, ...) takes its defaults from DEFAULTS.

Names are the dotted ROS parameter names (`graph.node_count`, `controller.rate_hz`, ...). A bad
value raises ConfigError naming the parameter.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, replace

LAWS = ("noise_floor", "paper", "local_jacobian")  # controller.law
STIFFNESS_SCALES = ("normalized", "paper")  # graph.stiffness_scale
NORMALIZATIONS = ("points", "none")  # features.normalize
POSE_MODES = ("end_effector", "moments")  # graph.pose_mode
MODAL_TERMS = ("always", "after_regions", "never")  # controller.modal_term
ADAPTATIONS = ("estimate", "paper")  # controller.adaptation

INF = float("inf")


class ConfigError(ValueError):
    pass


@dataclass(frozen=True)
class Param:
    name: str
    default: object
    description: str
    low: float | None = None  # numeric range (inclusive); for lists, of each element
    high: float | None = None
    choices: tuple | None = None
    runtime: bool = True  # may be changed while running (False: refused once started)


# fmt: off  (one parameter per entry, wrapped by hand at 99 columns)
PARAMETERS = [
    # graph (Section 4.1); defaults: the paper's experiment graph
    Param("graph.size", [0.03, 0.045, 0.0025], "superquadric semi-axes a_x, a_y, a_z (m)", 1e-4,
          10.0, runtime=False),
    Param("graph.squareness", [1.0, 1.0], "superquadric squareness a1 (latitude), a2 (longitude)",
          0.01, 2.0, runtime=False),
    Param("graph.node_count", 418, "number of graph nodes", 30, 20000, runtime=False),
    Param("graph.young_modulus", 1e9, "graph Young's modulus (Pa), arbitrary", 1e-6, 1e15,
          runtime=False),
    Param("graph.poisson_ratio", 0.4, "graph Poisson ratio", 0.0, 0.499, runtime=False),
    Param("graph.mass", 0.05, "graph total mass (kg), arbitrary", 1e-9, 1e6, runtime=False),
    Param("graph.num_modes", 20, "number of lowest modes used as features (m)", 1, 500,
          runtime=False),
    Param("graph.mode_indices", [0], "1-based mode numbers to use instead of 1..num_modes; [0] = "
          "unset", 0, 500, runtime=False),
    Param("graph.stiffness_scale", "normalized", "modal stiffness: 'normalized' (lambda_7 = 1) or "
          "'paper' (raw)", choices=STIFFNESS_SCALES, runtime=False),
    Param("graph.fit", True, "fit the graph's size and squareness to the cloud at start (Section "
          "4.1, graph from rest-shape measurements); false: the fixed graph.size and "
          "graph.squareness", runtime=False),
    Param("graph.pose_mode", "moments", "graph pose at t0: 'moments' (centroid + principal axes) "
          "or 'end_effector' (the experiments' rule)", choices=POSE_MODES, runtime=False),
    # propagation (Section 4.2.1)
    Param("propagation.c", 2.0, "weight-function shape constant c", 1e-3, 100.0, runtime=False),
    Param("propagation.r_s_initial", 2.0, "support size parameter at t0 (defines the support set "
          "N0)", 0.1, 1e3, runtime=False),
    Param("propagation.r_s_running", INF, "support size parameter while running (.inf allowed)",
          0.1, INF, runtime=False),
    Param("features.normalize", "points", "'points': divide features by l(t); 'none': the paper's "
          "raw sum", choices=NORMALIZATIONS, runtime=False),
    Param("features.camera_facing", True, "map visible points to the camera-facing hemisphere",
          runtime=False),
    Param("features.factored", True, "with r_s_running = inf on a lattice graph, factor the "
          "weights (the same features to 1e-13, faster); false: the (l, n0) weight matrix",
          runtime=False),
    Param("features.outlier_radius", 10.0, "drop points beyond this many graph max-semi-axes", 1.0,
          1e3, runtime=False),
    Param("features.min_points", 10, "hold still when fewer points than this remain", 1, 100000),
    Param("features.max_points", 3000, "larger clouds are thinned by a fixed index stride set at "
          "start (pixel stride: keeps the camera's sampling, so the features stay those of the "
          "full cloud)", 10, 10_000_000, runtime=False),
    # controller (Section 5)
    Param("controller.rate_hz", 15.0, "control rate (Hz)", 0.5, 1000.0, runtime=False),
    Param("controller.k_s", 0.1, "nominal feedback gain k_s", 1e-6, 1e4),
    Param("controller.k", 0.65, "dynamic-extension constant k = (1 - q) / q", 0.0, 100.0),
    Param("controller.k_d", 0.1, "robust feedback gain k_d", 0.0, 1e4),
    Param("controller.gamma", 800.0, "adaptation gain Gamma", 1e-6, 1e9),
    Param("controller.theta_min", 0.05, "lower projection bound of theta_hat", 1e-6,
          1.0),
    Param("controller.theta_max", 20.0, "upper projection bound of theta_hat", 1.0,
          1e6),
    Param("controller.rotation", False, "also command end-effector rotation (Section 7.3.7)",
          runtime=False),
    Param("controller.tick_on_cloud", False, "tick when a cloud arrives (at most "
          "controller.rate_hz; the timer then only holds still on stale input) instead of on the "
          "rate_hz timer", runtime=False),
    Param("controller.law", "noise_floor", "'noise_floor': the paper's law with its gains set by "
          "controller.time_constant and its command shrunk to zero at the measured noise floor; "
          "'paper': the paper's exact law (k_s, k_d as given); 'local_jacobian': the paper's law "
          "until it stalls, then Gauss-Newton on a Jacobian measured by probing "
          "(local_jacobian.*)", choices=LAWS, runtime=False),
    Param("controller.time_constant", 0.1, "noise-floor law: nominal "
          "closed-loop time constant (s), of the model's fastest feature motion; k_s and k_d keep "
          "their ratio", 0.05, 600.0, runtime=False),
    Param("controller.noise_threshold", 1.0, "noise-floor law: the command "
          "is scaled by (1 - this / rho)+, rho = mean((z / sigma_z)^2) with sigma_z the noise of "
          "z, estimated online (rho is 1 at the noise floor)", 0.0, 100.0, runtime=False),
    Param("controller.converge_noise", 1.5, "noise-floor law: converged "
          "when rho, averaged over 1 s, stays below this for controller.converge_ticks ticks", 0.1,
          1e6, runtime=False),
    Param("controller.region_count", 8, "noise-floor law: > 0 also servos the means of this many "
          "regions of the goal cloud (k-means), each manipulation point moving against the error "
          "of the regions near it (regions.py); 0: the modal features only, as the paper", 0, 200,
          runtime=False),
    Param("controller.residual_share", 0.5, "noise-floor law with controller.region_count: share "
          "of each manipulation point's position command that comes from its surface residual "
          "(the seen surface's offset from the goal's along the goal's normals, near the point; "
          "surface_residuals.py), the rest from the region means; 0: region means only",
          0.0, 1.0, runtime=False),
    Param("controller.residual_length", 1.0, "noise-floor law with residuals: each manipulation "
          "point's surface residual weighs the goal's surface by exp(-distance / (this x the "
          "goal's RMS radius)); smaller: the surface nearer the point", 0.05, 10.0,
          runtime=False),
    Param("controller.single_residual_length", 0.3, "noise-floor law with residuals and one "
          "manipulation point: controller.residual_length for that point (nearer: a push toward "
          "a vise bows the far surface the other way)", 0.05, 10.0, runtime=False),
    Param("controller.position_points", 500, "noise-floor law with surface residuals: a "
          "cloud of more points than this is paired with the goal as the means of cubes sized "
          "at start so that the goal fills about this many, each weighing the points it holds "
          "(the region means read every point); 0: every point is paired", 0, 1000000,
          runtime=False),
    Param("controller.residual_guard", True, "noise-floor law with residuals: the region "
          "means may slow a manipulation point's surface-residual pull but not reverse it (the "
          "part of the region term against it is cut); false: the two terms simply add",
          runtime=False),
    Param("controller.region_time_constant", 0.15, "noise-floor law: "
          "time constant (s) of the region-mean term", 0.05, 600.0, runtime=False),
    Param("controller.rotation_time_constant", 0.5, "noise-floor law with "
          "controller.region_count and controller.rotation: time constant (s) of the turn "
          "against the goal regions' best-fit rotation about each manipulation point", 0.05,
          600.0, runtime=False),
    Param("controller.turn_share", 1.0, "noise-floor law with controller.region_count and "
          "controller.rotation: share of the turn command that comes from the surface turns (a "
          "point-to-plane fit of the seen surface to the goal's near each manipulation point; "
          "surface_residuals.py), the rest from the region means' best-fit rotation", 0.0, 1.0,
          runtime=False),
    Param("controller.strip_ratio", 0.25, "noise-floor law with surface turns: a manipulation "
          "point whose goal patch of the turn fit is a strip, its second principal spread under "
          "this x its first (a cable, a wire), also turns against the region means' best-fit "
          "rotation, in the directions where its surface turn has not followed the gripper's "
          "turn (the learnt turn gain's shortfall; a strip's normals can be noise); 0: never",
          0.0, 1.0, runtime=False),
    Param("controller.turn_visibility", 0.0, "noise-floor law with controller.region_count and "
          "controller.rotation: > 0, a turn direction that the goal surface near a manipulation "
          "point shows less than this share of its best-seen one (a flat patch's normal, a rod's "
          "axis) is commanded in proportion; 0: every direction whole", 0.0, 1.0, runtime=False),
    Param("controller.modal_term", "never", "noise-floor law with "
          "controller.region_count: 'always' servo the modal features too, 'after_regions' only "
          "while the region means are at their noise floor, 'never': region means only",
          choices=MODAL_TERMS, runtime=False),
    Param("controller.adaptation", "estimate", "noise-floor law: 'estimate' fits "
          "theta to how fast the features really moved under the commands applied, and the "
          "gains follow it; 'paper' uses the paper's update theta -= dt / gamma Y^T e_s (the "
          "paper's law always does)", choices=ADAPTATIONS, runtime=False),
    Param("controller.stall_travel", 0.01, "noise-floor law: hold still, as "
          "when converged, once a manipulation point has moved this far (m) since rho (averaged "
          "over 1 s) last fell by 10 %, and 2 s have passed since: the law is moving without "
          "progress; servo again when rho grows controller.resume_factor^2 times; 0: never", 0.0,
          10.0, runtime=False),
    Param("controller.converge_rel_tol", 0.1, "paper's law: converged when ||z|| < this x "
          "||e_s(t0)||, with controller.converge_speed, for controller.converge_ticks", 0.0, 1.0),
    Param("controller.converge_speed", 0.05, "paper's law: converged only while the unsaturated "
          "command speed is < this (m/s)", 0.0, 10.0),
    Param("controller.converge_ticks", 15, "converged after this many consecutive ticks that "
          "meet the convergence rule", 1, 100000),
    Param("controller.stop_on_convergence", True, "hold still once converged (or stalled), until "
          "the error grows past controller.resume_factor", runtime=True),
    Param("controller.resume_factor", 2.0, "a converged servo moves again when the error exceeds "
          "this x the convergence threshold for 0.5 s", 1.0, 100.0),
    # local-Jacobian refinement (controller.law = local_jacobian; not in the paper; fixed once
    # started)
    *[Param(f"local_jacobian.{name}", default, text, *limits, runtime=False)
      for name, default, text, *limits in (
        ("probe_step", 0.002, "displacement of every axis of every point at a probe pose (m)",
         1e-5, 0.05),
        ("probe_frames", 3, "feature vectors averaged at each probe pose", 1, 1000),
        ("step_frames", 6, "feature vectors averaged where a Gauss-Newton step ends", 1, 1000),
        ("settle_ticks", 1, "ticks held still at a pose before averaging", 0, 1000),
        ("position_tol", 1e-4, "a pose is reached when every point is this close (m)", 1e-6, 0.05),
        ("position_gain", 8.0, "proportional gain moving to a pose (1/s)", 0.01, 100.0),
        ("pose_timeout", 3.0, "s before an unreached pose is measured where the points are", 0.1,
         600.0),
        ("damping", 1e-3, "Levenberg damping, relative to the largest singular value of the "
         "whitened J", 0.0, 10.0),
        ("max_step", 0.01, "initial and largest trust radius of a Gauss-Newton step, per point "
         "(m)",
         1e-4, 1.0),
        ("min_step", 2e-4, "a Gauss-Newton step shorter than this (m, per point) ends the steps: "
         "polish", 0.0, 0.1),
        ("stall_window", 2.0, "s over which the paper's law must reduce ||z|| by "
         "local_jacobian.stall_fraction, else probing starts", 0.1, 600.0),
        ("stall_fraction", 0.05, "share by which ||z|| must fall over "
         "local_jacobian.stall_window, else the paper's law has stalled and probing starts", 0.0,
         1.0),
        ("polish_gain", 0.5, "gain of the continuous Gauss-Newton that ends the refinement (1/s)",
         1e-4, 100.0),
        ("stall_motion", 5e-4, "polishing is done when no point moved this far (m, net) over "
         "local_jacobian.stall_window", 0.0, 0.1),
        ("polish_time", 8.0, "polishing is done after this long at most (s)", 0.0, 600.0),
        ("max_probes", 2, "probe rounds per goal", 1, 1000),
        ("max_travel", 0.03, "no step ends further than this from where refinement began (m, per "
         "point)", 1e-3, 10.0),
        ("whiten", True, "Gauss-Newton in noise-whitened features (covariance from the probe "
         "frames); false: raw"),
    )],
    # measurement gate (not in the paper: hold still on artifacts; gate.enabled false reproduces
    # the paper)
    Param("gate.enabled", True, "hold still while a cloud looks like an artifact, not a "
          "shape change"),
    Param("gate.count_jump", 0.15, "a point-count change smaller than this share of "
          "its recent median never flags an artifact", 0.01, 10.0),
    Param("gate.count_sigma", 5.0, "a point-count change within this many robust "
          "standard deviations (1.4826 MAD) of the recent counts never flags an artifact", 0.0,
          1000.0),
    Param("gate.innovation", 6.0, "feature change beyond this x its running mean "
          "(after the predicted one) flags an artifact", 1.0, 1000.0),
    Param("gate.extent_margin", 0.3, "the object's recent extent is grown by this "
          "fraction of its size before points beyond it count (gate.extent_fraction)", 0.0, 10.0),
    Param("gate.extent_fraction", 0.05, "flag an artifact when more than this "
          "share of the cloud lies beyond the grown extent (gate.extent_margin)", 0.0, 1.0),
    Param("gate.settle_ticks", 5, "clean ticks before servoing resumes", 1, 1000),
    Param("gate.max_hold", 5.0, "s of self-consistent gated measurements before they "
          "are accepted", 0.1, 600.0),
    # frames
    Param("frames.base_frame", "base_link", "frame of ee_pose and of the commanded twist"),
    Param("frames.camera_frame", "", "expected frame_id of points; empty accepts any"),
    Param("frames.camera_to_base", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], "pose of the camera frame "
          "in the base frame [x, y, z, qx, qy, qz, qw]", -1e3, 1e3, runtime=False),
    Param("frames.source", "parameter", "where camera -> base comes from: 'parameter' "
          "(frames.camera_to_base) or 'tf' (looked up at each cloud's stamp; needs tf2_ros)",
          choices=("parameter", "tf"), runtime=False),
    Param("frames.ee_frame", "", "frames.source = tf: the end-effector frame, looked up in the "
          "base frame at each cloud's stamp instead of the ee_pose topic; empty: ee_pose",
          runtime=False),
    Param("frames.tf_timeout", 0.05, "frames.source = tf: seconds a lookup at a cloud's stamp "
          "waits for its transform (a tick retries before holding)", 0.0, 1.0, runtime=False),
    Param("frames.grasp_offset", [0.0, 0.0, 0.0], "manipulation point in the end-effector frame "
          "(m): x, y, z for every arm, or one x, y, z per arm in manipulators order", -10.0, 10.0,
          runtime=False),
    # safety
    Param("safety.max_travel", 0.10, "hold still once a manipulation point is this far (m) from "
          "where the servo started; 0: no limit", 0.0, 100.0),
    Param("safety.max_turn", 0.8, "hold still once an end effector has turned this far (rad) "
          "from its orientation when the servo started; 0: no limit", 0.0, 3.2),
    Param("safety.min_separation", 0.03, "with several manipulators: the part of two "
          "manipulation points' velocities that brings them closer is taken out while they are "
          "within this distance (m) of each other; 0: off", 0.0, 10.0),
    Param("safety.max_linear_speed", 0.02, "hard cap on commanded linear speed (m/s)", 0.0, 1.0),
    Param("safety.max_angular_speed", 0.2, "hard cap on commanded angular speed (rad/s)", 0.0,
          3.2),
    Param("safety.cloud_timeout", 0.5, "seconds without a fresh cloud before holding still",
          0.01, 60.0),
    Param("safety.pose_timeout", 0.2, "seconds without a fresh pose before holding still", 0.01,
          60.0),
    Param("safety.require_enable", False, "refuse ~/start and hold still unless the enable "
          "topic (std_msgs/Bool, a deadman) is held true, fresh within safety.enable_timeout",
          runtime=False),
    Param("safety.enable_timeout", 0.2, "seconds an enable message counts for "
          "(safety.require_enable)", 0.01, 10.0),
    Param("safety.workspace_min", [-10.0, -10.0, -10.0], "lower corner of the allowed "
          "manipulation-point box (base frame, m), cut to where the servo started +- "
          "safety.max_travel: the tighter holds (~/status workspace_bound)", -1e3, 1e3),
    Param("safety.workspace_max", [10.0, 10.0, 10.0], "upper corner of the allowed box (m)", -1e3,
          1e3),
    Param("moveit.status_topic", "", "MoveIt Servo's status (moveit_msgs/ServoStatus, e.g. "
          "/servo_node/status): hold while it halts for a singularity, a collision or a joint "
          "bound; empty: off", runtime=False),
    Param("manipulators", [""], "names of the arms whose end effectors the servo drives, one "
          "manipulation point each, in order: each reads <name>/ee_pose and publishes "
          "<name>/twist_cmd (remappable); [''] (default): one arm on ee_pose and twist_cmd",
          runtime=False),
    Param("twist_stamped", False, "publish TwistStamped (MoveIt Servo) instead of Twist",
          runtime=False),
    Param("goal.store", "", "folder where every goal set or captured is written at once, "
          "atomically (goal.ply, base frame); empty: $ROS_HOME/modal_servo (~/.ros/modal_servo)",
          runtime=False),
    Param("goal.resume", False, "at start, take the goal stored in goal.store (a restart after a "
          "capture); goal_cloud_path wins when set", runtime=False),
    Param("goal_cloud_path", "", "PLY/PCD/.npy goal cloud (base frame) loaded at start; empty: "
          "none"),
    Param("autostart", False, "start servoing as soon as a goal, a cloud and a pose are there"),
]
# fmt: on
PARAMETER_TABLE = {p.name: p for p in PARAMETERS}
DEFAULTS = {p.name: p.default for p in PARAMETERS}  # every parameter's default, by name
CLUSTER_SELECTIONS = ("largest", "nearest")  # cluster.select


def _frame(name: str, description: str) -> Param:
    """servo_node's frames.* parameter as the segmenter reads it: its default, fixed once up."""
    return replace(PARAMETER_TABLE[name], description=description, runtime=False)


# fmt: off  (segmenter_node's parameters: core/perception/segment.py's stages; frames.* are
# servo_node's, with their defaults)
SEGMENTER_PARAMETERS = [
    _frame("frames.base_frame", "frame of the crop box and the plane test"),
    _frame("frames.camera_frame", "expected frame_id of raw_points; empty accepts any"),
    _frame("frames.camera_to_base", "camera pose in the base frame [x, y, z, qx, qy, qz, qw]"),
    _frame("frames.source", "'parameter' (frames.camera_to_base) or 'tf'"),
    _frame("frames.tf_timeout", "frames.source = tf: seconds a lookup waits for the raw cloud's "
           "transform"),
    Param("crop.min", [-1.0, -1.0, -1.0], "crop box corner, base frame (m)", -100.0, 100.0),
    Param("crop.max", [1.0, 1.0, 1.0], "crop box corner, base frame (m)", -100.0, 100.0),
    Param("voxel.size", 0.0, "voxel grid size (m); 0: none", 0.0, 1.0),
    Param("plane.enabled", True, "remove the dominant level plane (table)"),
    Param("plane.threshold", 0.004, "points this close to the plane are the table (m)", 0.0, 1.0),
    Param("plane.max_tilt", 20.0, "deg between the plane's normal and the base z axis", 0.0,
          90.0),
    Param("plane.min_fraction", 0.1, "smallest share of the points a plane must hold to be "
          "removed", 0.0, 1.0),
    Param("plane.iterations", 100, "RANSAC hypotheses", 1, 100000),
    Param("colour.enabled", False, "HSV window, when rgb is present"),
    Param("colour.hue_min", 0.0, "0-1; above hue_max: the window wraps through red", 0.0, 1.0),
    Param("colour.hue_max", 1.0, "0-1", 0.0, 1.0),
    Param("colour.saturation_min", 0.0, "0-1", 0.0, 1.0),
    Param("colour.value_min", 0.0, "0-1", 0.0, 1.0),
    Param("cluster.tolerance", 0.01, "neighbour distance (m) within one cluster", 1e-6, 10.0),
    Param("cluster.min_points", 30, "smallest cluster kept", 1, 100000000),
    Param("cluster.select", "largest", "'largest' cluster, or the one 'nearest' "
          "cluster.near_point", choices=CLUSTER_SELECTIONS),
    Param("cluster.near_point", [0.0, 0.0, 0.0], "base frame (m), for cluster.select = nearest",
          -100.0, 100.0),
]
# fmt: on
SEGMENTER_TABLE = {p.name: p for p in SEGMENTER_PARAMETERS}
SEGMENTER_DEFAULTS = {p.name: p.default for p in SEGMENTER_PARAMETERS}


def _check(p: Param, value):
    d = p.default
    if isinstance(d, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"parameter '{p.name}' must be true or false, got {value!r}")
        return value
    if isinstance(d, str):
        if not isinstance(value, str):
            raise ConfigError(f"parameter '{p.name}' must be a string, got {value!r}")
        if p.choices and value not in p.choices:
            raise ConfigError(
                f"parameter '{p.name}' must be one of {list(p.choices)}, got {value!r}"
            )
        return value
    if isinstance(d, list) and d and isinstance(d[0], str):  # a list of names
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise ConfigError(f"parameter '{p.name}' must be a list of strings, got {value!r}")
        return list(value)
    if isinstance(d, list):
        if not isinstance(value, (list, tuple)) or any(isinstance(v, bool) for v in value):
            raise ConfigError(f"parameter '{p.name}' must be a list of numbers, got {value!r}")
        if p.name == "frames.grasp_offset":  # a triple per arm (checked against them below)
            if not value or len(value) % 3:
                raise ConfigError(f"parameter '{p.name}' must have 3 values (or 3 per arm), got "
                                  f"{len(value)}")
        elif p.name not in ("graph.mode_indices",) and len(value) != len(d):
            raise ConfigError(f"parameter '{p.name}' must have {len(d)} values, got {len(value)}")
        out = []
        for v in value:
            out.append(
                _check_number(
                    p, v, int if isinstance(d[0], int) and not isinstance(d[0], bool) else float
                )
            )
        return out
    return _check_number(p, value, int if isinstance(d, int) else float)


def _check_number(p: Param, value, kind):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"parameter '{p.name}' must be a number, got {value!r}")
    if kind is int and float(value) != int(value):
        raise ConfigError(f"parameter '{p.name}' must be an integer, got {value!r}")
    value = kind(value)
    if math.isnan(value):
        raise ConfigError(f"parameter '{p.name}' is NaN")
    if (p.low is not None and value < p.low) or (p.high is not None and value > p.high):
        raise ConfigError(f"parameter '{p.name}' = {value} is outside [{p.low}, {p.high}]")
    return value


def flatten(tree: dict, prefix: str = "") -> dict:
    """Nested YAML maps -> dotted names."""
    out = {}
    for key, value in tree.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, dict):
            out.update(flatten(value, name))
        else:
            out[name] = value
    return out


ARM_NAME = r"[A-Za-z_][A-Za-z0-9_]*"  # a manipulator's name: one ROS name token


# old names and values still read, each with a FutureWarning naming what replaced it
RENAMED = {"controller.regions": "controller.region_count"}
RENAMED_CHOICES = {"controller.law": {"calibrated": "noise_floor"}}


def renamed(values: dict) -> tuple[dict, list]:
    """
    Return `values` (flat) with renamed parameters and choices under their names now, and notes.

    ConfigError where a parameter is given under both its old and its new name.
    """
    out, notes = {}, []
    for name, value in values.items():
        new = RENAMED.get(name)
        if new is not None:
            if new in values:
                raise ConfigError(f"parameter '{name}' is now '{new}': give one of them, not both")
            notes.append(f"parameter '{name}' is now '{new}'")
            name = new
        choice = RENAMED_CHOICES.get(name, {})
        if isinstance(value, str) and value in choice:
            notes.append(f"parameter '{name}': {value!r} is now {choice[value]!r}")
            value = choice[value]
        out[name] = value
    return out, notes


def validate(values: dict) -> dict:
    """
    Defaults overlaid with `values` (flat), every value checked; unknown names refused.

    Renamed parameters and choices (RENAMED, RENAMED_CHOICES) are read under their new names,
    with a FutureWarning each.
    """
    values, notes = renamed(values)
    for note in notes:
        warnings.warn(f"{note}: the old name still works, for now", FutureWarning, stacklevel=2)
    merged = _overlaid(values, PARAMETER_TABLE, "parameter(s)")
    lo, hi = merged["safety.workspace_min"], merged["safety.workspace_max"]
    if any(a >= b for a, b in zip(lo, hi)):
        raise ConfigError(
            "parameter 'safety.workspace_min' must be below 'safety.workspace_max' on every axis"
        )
    arms = merged["manipulators"]
    if not arms or len(set(arms)) != len(arms) or not all(
        re.fullmatch(ARM_NAME, a) or a == "" and len(arms) == 1 for a in arms
    ):
        raise ConfigError(
            f"parameter 'manipulators' must be distinct names of letters, digits and _ (not "
            f"starting with a digit), or [''] for one unnamed arm; got {arms}"
        )
    offsets = len(merged["frames.grasp_offset"]) // 3
    if offsets not in (1, len(arms)):
        raise ConfigError(
            f"parameter 'frames.grasp_offset' must have 3 values, or 3 per arm of manipulators "
            f"({len(arms)} arms: {3 * len(arms)}); got {3 * offsets}"
        )
    if merged["controller.theta_min"] > 1.0 or merged["controller.theta_max"] < 1.0:
        raise ConfigError(
            "parameters 'controller.theta_min' <= 1 <= 'controller.theta_max' required"
        )
    return merged


def validate_segmenter(values: dict) -> dict:
    """Return the segmenter's defaults overlaid with `values` (flat), checked; unknown refused."""
    return _overlaid(values, SEGMENTER_TABLE, "segmenter parameter(s)")


def _overlaid(values: dict, table: dict, kind: str) -> dict:
    """Return a table's defaults overlaid with `values`, each checked; ConfigError names one."""
    unknown = sorted(set(values) - set(table))
    if unknown:
        raise ConfigError(f"unknown {kind}: {', '.join(unknown)}")
    merged = {name: p.default for name, p in table.items()}
    for name, value in values.items():
        merged[name] = _check(table[name], value)
    return merged
