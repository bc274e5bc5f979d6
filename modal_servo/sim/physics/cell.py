"""
Simulated robot-camera cell.

Object FEM + velocity-controlled grippers + depth camera + events.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from ...core.model.frames import transform_points
from ...core.model.tetmesh import boundary_faces
from .camera import CameraSpec, DepthCamera, box, card
from .fem import InversionError, QuasiStaticSolver
from .objects import DeformableObject


@dataclass
class Event:
    """
    Scripted disturbance active on [start, end) s.

    kind: 'occluder', 'push', 'leak' or 'release' (the vise lets go of its nodes within `radius`
    of `center`, the paper's end tucked into the vise and pulled out (7.3.4); end it at .inf).
    """

    kind: str
    start: float
    end: float
    center: tuple = (
        0.0,
        0.0,
        0.0,
    )  # occluder centre / push contact point / leak centre (base frame, m)
    size: tuple = (0.06, 0.06)  # occluder card size (m)
    displacement: tuple = (0.0, 0.0, 0.0)  # push: probe displacement at full depth (m)
    radius: float = 0.015  # m: push contact radius, leak spread, release reach
    count: int = 40  # leak: number of background points

    def __post_init__(self):
        if self.kind not in ("occluder", "push", "leak", "release"):
            raise ValueError(
                f"event.kind must be occluder, push, leak or release, got {self.kind!r}"
            )
        if not self.end > self.start:
            raise ValueError(
                f"event {self.kind}: end ({self.end}) must be after start ({self.start})"
            )


@dataclass
class Gripper:
    position: np.ndarray  # (3,) m, base frame (the manipulation point)
    rotation: np.ndarray  # (3, 3)
    command: np.ndarray = field(default_factory=lambda: np.zeros(6))  # [vx vy vz wx wy wz]
    command_age: float = np.inf  # s since the command arrived


@dataclass
class Fixture:
    """What holds the object through one stage (the vise, the grasps), and where it starts."""

    fixed: np.ndarray  # (N,) bool, nodes held by the vise
    fixed_at: np.ndarray  # (N, 3) m, where the vise holds them
    groups: list  # k arrays of node indices, the nodes each gripper holds
    rel: list  # k (n_i, 3) m, those nodes from the grasp point, at the start orientation
    points: np.ndarray  # (k, 3) m, the grasp points at the stage's start
    x: np.ndarray  # (N, 3) m, the nodes at the stage's start


class SimulatedCell:
    """
    Quasi-static object, k velocity-controlled grippers, one depth camera.

    Base frame = world.
    """

    def __init__(
        self,
        obj: DeformableObject,
        camera: CameraSpec = CameraSpec(),
        formulation="neohookean",
        max_linear_speed=0.05,
        max_angular_speed=0.5,
        command_timeout=0.5,
        seed=0,
        events: list | None = None,
        solver_tolerance: float = 5e-5,
    ):
        self.object = obj
        self.solver = QuasiStaticSolver(
            obj.nodes,
            obj.tets,
            obj.young_modulus,
            obj.poisson_ratio,
            formulation,
            tolerance=solver_tolerance,
        )
        self.camera = DepthCamera(camera, seed=seed)
        self.faces = boundary_faces(obj.tets)
        self.max_linear_speed = max_linear_speed
        self.max_angular_speed = max_angular_speed
        self.command_timeout = command_timeout
        self.events = list(events or [])
        self.rng = np.random.default_rng(seed + 1)
        self.fixture = Fixture(
            obj.fixed.copy(), obj.nodes.copy(), list(obj.grasp_groups),
            [obj.nodes[g] - p for g, p in zip(obj.grasp_groups, obj.grasp_points)],
            np.asarray(obj.grasp_points, float).copy(), obj.nodes.copy(),
        )
        self.reset()

    # ---- state ---------------------------------------------------------------------------
    def reset(self):
        """Return to the start of the stage: its nodes, its grasp points, no turn, time 0."""
        self.time = 0.0
        self.x = self.fixture.x.copy()
        self.grippers = [Gripper(p.copy(), np.eye(3)) for p in self.fixture.points]
        self._push_origin = {}
        self._last_motion = np.zeros_like(self.x)
        self.stalls = 0  # steps in which the grippers could not move without tearing the object

    @property
    def camera_to_base(self) -> np.ndarray:
        return self.camera.camera_to_base

    def gripper_pose(self, i=0) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.grippers[i].rotation
        T[:3, 3] = self.grippers[i].position
        return T

    def _active(self, kind):
        return [e for e in self.events if e.kind == kind and e.start <= self.time < e.end]

    def begin_stage(self, grasp_at, fix_grasped: bool = True, events: list | None = None):
        """
        Change the hold where the object is now, for the next stage of a staged task (7.3.5).

        fix_grasped: the grippers' nodes join the vise where they are. The grippers then let go
        and take new grasps at grasp_at (fractions of the object's rest bounding box, as
        object.grasp_at), at no turn. The stage starts here (reset comes back to it), with its
        own events.
        """
        from .objects import grasp_nodes

        fixed = self.fixture.fixed.copy()
        if fix_grasped:
            fixed[np.concatenate(self.fixture.groups)] = True
        groups, centres = grasp_nodes(self.object.nodes, ~fixed, grasp_at)
        points = self.x[centres].copy()
        rel = [self.x[g] - p for g, p in zip(groups, points)]
        self.fixture = Fixture(fixed, self.x.copy(), groups, rel, points, self.x.copy())
        self.events = list(events or [])
        self.reset()

    def _constraints(self):
        constrained = self.fixture.fixed.copy()
        for e in self._active("release"):
            constrained &= np.linalg.norm(self.fixture.fixed_at - np.asarray(e.center),
                                          axis=1) > e.radius
        prescribed = self.fixture.fixed_at.copy()
        for g, rel, grip in zip(self.fixture.groups, self.fixture.rel, self.grippers):
            constrained[g] = True
            prescribed[g] = grip.position + rel @ grip.rotation.T
        for e in self._active("push"):
            # the probe presses in over the first half of the window and holds until it ends,
            # moving the contact nodes from where they were when the push began
            depth = min(1.0, 2.0 * (self.time - e.start) / (e.end - e.start))
            if id(e) not in self._push_origin:
                near = np.linalg.norm(self.x - np.asarray(e.center), axis=1) <= e.radius
                self._push_origin[id(e)] = (near & ~constrained, self.x.copy())
            near, origin = self._push_origin[id(e)]
            constrained[near] = True
            prescribed[near] = origin[near] + depth * np.asarray(e.displacement)
        return constrained, prescribed

    # ---- motion --------------------------------------------------------------------------
    def command(self, twists):
        """Velocity commands, (k, 6) [v (m/s), w (rad/s)] per gripper in the base frame."""
        twists = np.atleast_2d(np.asarray(twists, dtype=float))
        for grip, tw in zip(self.grippers, twists):
            grip.command = np.where(np.isfinite(tw), tw, 0.0)
            grip.command_age = 0.0

    def step(self, dt: float):
        """
        Advance dt seconds: integrate gripper velocities (speed-limited, timed out).

        Re-solve.
        """
        previous = [(g.position.copy(), g.rotation.copy()) for g in self.grippers]
        for grip in self.grippers:
            v, w = grip.command[:3].copy(), grip.command[3:].copy()
            if grip.command_age > self.command_timeout:
                v[:], w[:] = 0.0, 0.0
            sv, sw = np.linalg.norm(v), np.linalg.norm(w)
            if sv > self.max_linear_speed:
                v *= self.max_linear_speed / sv
            if sw > self.max_angular_speed:
                w *= self.max_angular_speed / sw
            grip.position = grip.position + v * dt
            grip.rotation = Rotation.from_rotvec(w * dt).as_matrix() @ grip.rotation
            grip.command_age += dt
        self.time += dt
        constrained, prescribed = self._constraints()
        guess = self.x + self._last_motion  # predictor: the object keeps moving as it just did
        try:
            x_new = self.solver.solve(guess, constrained, prescribed)
        except InversionError:  # the object resists: the grippers stall where they were
            for grip, (p, R) in zip(self.grippers, previous):
                grip.position, grip.rotation = p, R
            self.stalls += 1
            self._last_motion = np.zeros_like(self.x)
            return
        self._last_motion = x_new - self.x
        self.x = x_new

    def move_grippers_to(self, positions, rotations=None, steps=20):
        """Move the grippers quasi-statically to target poses in `steps` increments (goals)."""
        start = [(g.position.copy(), g.rotation.copy()) for g in self.grippers]
        positions = np.atleast_2d(positions)
        for s in range(1, steps + 1):
            a = s / steps
            for i, grip in enumerate(self.grippers):
                grip.position = (1 - a) * start[i][0] + a * positions[i]
                if rotations is not None:
                    rv = Rotation.from_matrix(rotations[i] @ start[i][1].T).as_rotvec()
                    grip.rotation = Rotation.from_rotvec(a * rv).as_matrix() @ start[i][1]
            constrained, prescribed = self._constraints()
            self.x = self.solver.solve(self.x, constrained, prescribed)

    # ---- sensing -------------------------------------------------------------------------
    def observe(self, noise: bool = True):
        """
        Observe the object.

        Returns the segmented cloud (l, 3) in the camera frame and each point's lattice pixel
        (-1: leaked).
        """
        occluders = [
            card(e.center, self.camera.spec.position - np.asarray(e.center), e.size)
            for e in self._active("occluder")
        ]
        pts, pixels = self.camera.capture(self.x, self.faces, occluders, noise=noise)
        for e in self._active("leak"):
            leak = np.asarray(e.center) + self.rng.normal(0.0, e.radius, (e.count, 3))
            pts = np.concatenate([pts, transform_points(np.linalg.inv(self.camera_to_base), leak)])
            pixels = np.concatenate([pixels, np.full(e.count, -1)])
        return pts, pixels

    def observe_raw(self, noise: bool = True):
        """
        Observe the raw scene: the object, a table under it, clutter on the table, the grippers.

        Returns (points (n, 3) camera frame, pixels (n,), labels (n,): 0 the object, 1 the table,
        2 clutter, 3 grippers, and colours (n, 3) in [0, 1]: the object orange, the rest not).
        """
        lo, hi = self.x.min(axis=0), self.x.max(axis=0)
        centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        table_z = lo[2] - 0.01  # 1 cm below the object's lowest point
        reach = np.linalg.norm(half[:2]) + 0.08
        side = 2 * reach + 0.3
        scenery = [(box([centre[0], centre[1], table_z - 0.005], [side, side, 0.01]), 1)]
        for angle in (0.3, 2.4, 4.2):  # clutter around the object, on the table
            c = centre[:2] + reach * np.array([np.cos(angle), np.sin(angle)])
            scenery.append((box([c[0], c[1], table_z + 0.02], [0.04, 0.05, 0.04]), 2))
        for grip in self.grippers:  # the gripper's body, beside the grasp and outward (touching
            out = grip.position[:2] - centre[:2]  # the object, not hiding it from the camera)
            out = 0.02 * out / max(np.linalg.norm(out), 1e-9)
            body = [grip.position[0] + out[0], grip.position[1] + out[1], grip.position[2]]
            scenery.append((box(body, [0.02, 0.02, 0.03]), 3))
        occluders = [card(e.center, self.camera.spec.position - np.asarray(e.center), e.size)
                     for e in self._active("occluder")]
        pts, pixels, part = self.camera.capture(self.x, self.faces, occluders, noise=noise,
                                                scenery=[mesh for mesh, _ in scenery])
        kinds = np.r_[0, [k for _, k in scenery]][part]
        palette = np.array([[0.95, 0.55, 0.1], [0.55, 0.55, 0.55], [0.2, 0.4, 0.9],
                            [0.15, 0.15, 0.15]])
        rgb = np.clip(palette[kinds] + self.rng.normal(0, 0.03, (len(kinds), 3)), 0, 1)
        return pts, pixels, kinds, rgb

    def surface_points(self) -> np.ndarray:
        """Noise-free vertices of the boundary faces (n, 3), base frame."""
        return self.x[np.unique(self.faces)]
