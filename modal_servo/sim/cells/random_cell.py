"""
Randomized cells for `modal-servo sweep`: object, grasp, camera, point stream, latency, robot.

One draw is a plain dict (JSON-ready) that `cell_from_draw` turns into a Scenario and CellEffects.
The distributions are wide on purpose: a user's cell differs from the shipped scenarios in all of
these at once, and sets only the frames, the rate and the speed cap.
"""

from __future__ import annotations

import numpy as np

from ..physics.effects import STREAMS, CellEffects
from .scenario import Scenario

# nominal dimensions (m) of each kind, scaled by the draw
NOMINAL = {
    "sheet": {"size": (0.16, 0.12, 0.01)},
    "wire": {"length": 0.24, "thickness": 0.008},
    "tube": {"length": 0.16, "outer_radius": 0.015, "wall": 0.004},
    "block": {"size": (0.08, 0.06, 0.04)},
    "liver": {"size": (0.14, 0.09, 0.05)},
}
NOMINAL_E = {"sheet": 2e5, "wire": 1e6, "tube": 3e5, "block": 1e4, "liver": 5e3}
SOLVER_TOLERANCE = (
    3e-4  # m: equilibrium to 0.3 mm per Newton step (the scenarios: 0.05 mm), 1.6x faster
)
# kinds that can hold several grasp points (a rod or a tube is grasped once)
MULTI_GRASP = ("sheet", "liver", "block")
TURN_SHARE = 1 / 3  # share of cells whose goal also turns the grippers
MAX_TURN_DEG = 30.0  # such a goal turns each gripper 0-30 degrees about a random axis
PUSH_SHARE = 1 / 3  # share of sheet cells whose goal pushes the free edge down toward the vise
ROLL_TURN_DEG = (10.0, 30.0)  # a roll cell turns its sheet this much about its long axis
ROLL_TILT_DEG = 20.0  # ... about an axis up to this far from the long axis


def _grasp_region(kind: str, rng) -> np.ndarray:
    """One grasp as fractions of the bounding box (-0.5..0.5) on the object's free part."""
    if kind == "sheet":  # vise on the -x edge: anywhere on the free half, top surface
        return np.array([rng.uniform(0.15, 0.5), rng.uniform(-0.4, 0.4), 0.5])
    if kind in ("wire", "tube"):  # vise on the -x end
        return np.array([rng.uniform(0.1, 0.5), 0.0, 0.5 if kind == "tube" else 0.0])
    return np.array(
        [rng.uniform(-0.35, 0.35), rng.uniform(-0.35, 0.35), 0.5]
    )  # block, liver: on top


def draw_turns(kind: str, points: int, seed: int, share: float = TURN_SHARE) -> list | None:
    """
    Draw the goal's gripper turns of one cell: (points, 3) rotation vectors (rad), or None.

    From the cell's own seed, so that adding turns left every earlier draw as it was. A turn
    about a rod's or a tube's own axis changes no surface a camera sees (a round section turns
    into itself), so theirs are drawn across the axis; several grippers turn about one axis, each
    by its own angle.
    """
    rng = np.random.default_rng([seed, 17])
    if rng.random() >= share:
        return None
    axis = rng.normal(size=3)
    if kind in ("wire", "tube"):
        axis[0] = 0.0
    axis /= np.linalg.norm(axis)
    angles = np.radians(rng.uniform(0.0, MAX_TURN_DEG, points))
    return [(a * axis).tolist() for a in angles]


def draw_push(points: int, magnitude: float, seed: int) -> list | None:
    """
    Draw a sheet's push toward its vise: (points, 3) goal translations (m), or None.

    Down and toward the vise (-x), so that the compressed sheet buckles (DECISIONS, known limits);
    from the cell's own seed, so that the other draws are as they were.
    """
    rng = np.random.default_rng([seed, 29])
    if rng.random() >= PUSH_SHARE:
        return None
    toward = rng.uniform(0.5, 1.0)  # of the push down, toward the vise
    direction = np.array([-toward, 0.0, -1.0]) / np.hypot(toward, 1.0)
    return [
        (magnitude * direction + 0.2 * magnitude * rng.uniform(-1, 1, 3) * (points > 1)).tolist()
        for _ in range(points)
    ]


def draw_cell(
    rng: np.random.Generator,
    points: int,
    duration: float,
    turn_share: float = TURN_SHARE,
    kind: str | None = None,
) -> dict:
    """One random cell with `points` grasp points (1-3); turn_share: see draw_turns."""
    kinds = list(NOMINAL) if points == 1 else list(MULTI_GRASP)
    drawn = kinds[rng.integers(len(kinds))]  # drawn even when given: the same stream after it
    kind = kind or drawn
    scale = float(np.exp(rng.uniform(np.log(0.5), np.log(2.0))))
    stiffness = float(np.exp(rng.uniform(np.log(0.3), np.log(3.0))))
    grasps = []
    while len(grasps) < points:  # grasps at least 30 % of the box apart
        g = _grasp_region(kind, rng)
        if all(np.linalg.norm((g - h)[:2]) >= 0.3 for h in grasps):
            grasps.append(g)
    distance = rng.uniform(0.3, 0.8) * max(1.0, scale)  # a larger object is seen from further away
    elevation = np.radians(rng.uniform(35.0, 90.0))
    azimuth = rng.uniform(0.0, 2 * np.pi)
    width = int(rng.choice([160, 240, 320, 480, 640]))
    magnitude, moves = _draw_moves(rng, points)
    stream = STREAMS[rng.integers(len(STREAMS))]
    draw = {
        "kind": kind,
        "points": points,
        "scale": scale,
        "stiffness": stiffness,
        "grasp_at": [g.tolist() for g in grasps],
        "camera": {
            "distance": float(distance),
            "elevation_deg": float(np.degrees(elevation)),
            "azimuth_deg": float(np.degrees(azimuth)),
            "width": width,
            "height": width * 3 // 4,
            "fov_deg": float(rng.uniform(55.0, 75.0)),
            "target_points": float(np.exp(rng.uniform(np.log(100), np.log(3000)))),
            "depth_noise": float(rng.uniform(0.0003, 0.002)),
            "dropout": float(rng.uniform(0.0, 0.2)),
        },
        "stream": stream,
        "voxel_size": float(rng.uniform(0.003, 0.008)),
        "latency_ticks": int(rng.integers(0, 3)),
        "robot_lag": float(rng.uniform(0.0, 0.1)),
        "robot_gain": rng.uniform(0.8, 1.2, 3).tolist(),
        "max_linear_speed": float(rng.uniform(0.01, 0.03)),
        "goal_translation": [m.tolist() for m in moves],
        "duration": float(duration),
        "seed": int(rng.integers(0, 2**31 - 1)),
    }
    draw["goal_turn"] = draw_turns(kind, points, draw["seed"], turn_share)
    push = draw_push(points, magnitude, draw["seed"]) if kind == "sheet" else None
    draw["goal_class"] = "push to vise" if push else "turn" if draw["goal_turn"] else "free"
    if push:
        draw["goal_translation"] = push
    return draw


def _draw_moves(rng: np.random.Generator, points: int) -> tuple[float, list]:
    """Return (magnitude m, one (3,) move a grasp): 1-4 cm one way, several grasps +-30 %."""
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    magnitude = rng.uniform(0.01, 0.04)
    moves = [
        magnitude * direction + 0.3 * magnitude * rng.uniform(-1, 1, 3) * (points > 1)
        for _ in range(points)
    ]
    return magnitude, moves


def draw_roll_cell(rng: np.random.Generator, duration: float) -> dict:
    """
    One random cell whose goal rolls a sheet: the grasp spans its free end, the turn twists it.

    The camera, stream, latency, robot, size, stiffness and move are drawn as in `draw_cell`; the
    gripper holds 50-100 % of the free edge, two node rows deep, and the goal turns it 10-30
    degrees (either way) about an axis within 20 degrees of the sheet's long axis and moves it
    1-4 cm in a random direction (not draw_push's; a move toward the vise can still come up).
    """
    draw = draw_cell(rng, 1, duration, turn_share=0.0, kind="sheet")
    own = np.random.default_rng([draw["seed"], 41])
    width = draw["scale"] * NOMINAL["sheet"]["size"][1]
    spacing = draw["scale"] * NOMINAL["sheet"]["size"][0] / 12  # the sheet mesh's 12 cells in x
    draw["grasp_at"] = None
    draw["grasp_span"] = [float(own.uniform(0.5, 1.0) * width), float(1.05 * spacing)]
    tilt = np.radians(own.uniform(0.0, ROLL_TILT_DEG))
    swing = own.uniform(0.0, 2 * np.pi)
    axis = np.array([np.cos(tilt), np.sin(tilt) * np.cos(swing), np.sin(tilt) * np.sin(swing)])
    angle = np.radians(own.uniform(*ROLL_TURN_DEG)) * own.choice([-1.0, 1.0])
    draw["goal_turn"] = [(angle * axis).tolist()]
    direction = own.normal(size=3)
    draw["goal_translation"] = [
        (own.uniform(0.01, 0.04) * direction / np.linalg.norm(direction)).tolist()
    ]
    draw["goal_class"] = "roll"
    return draw


def object_extent(kind: str, scale: float) -> np.ndarray:
    """(3,) bounding-box size of a scaled object at rest (m)."""
    n = NOMINAL[kind]
    if kind == "wire":
        return scale * np.array([n["length"], n["thickness"], n["thickness"]])
    if kind == "tube":
        return scale * np.array([n["length"], 2 * n["outer_radius"], 2 * n["outer_radius"]])
    return scale * np.asarray(n["size"])


def cell_from_draw(draw: dict) -> tuple[Scenario, CellEffects]:
    """Return the Scenario (object, camera, goal) and CellEffects of one draw."""
    kind, scale = draw["kind"], draw["scale"]
    obj = {"kind": kind, "young_modulus": NOMINAL_E[kind] * draw["stiffness"]}
    if draw.get("grasp_span"):  # the sheet's own grasp on its free edge, this wide and deep
        obj["grasp_width"], obj["grasp_depth"] = draw["grasp_span"]
    else:
        obj["grasp_at"] = draw["grasp_at"]
    for name, value in NOMINAL[kind].items():
        obj[name] = [scale * v for v in value] if isinstance(value, tuple) else scale * value
    cam = draw["camera"]
    el, az = np.radians(cam["elevation_deg"]), np.radians(cam["azimuth_deg"])
    view = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    position = cam["distance"] * view
    up = (0.0, 0.0, 1.0) if cam["elevation_deg"] < 80 else (-np.cos(az), -np.sin(az), 0.0)
    width, height = cam["width"], cam["height"]
    f = 0.5 * width / np.tan(np.radians(cam["fov_deg"]) / 2)
    extent = object_extent(kind, scale)
    seen = (
        f * f * extent[0] * max(extent[1], extent[2]) / cam["distance"] ** 2
    )  # pixels on the object, about
    stride = max(1, int(round(np.sqrt(seen / cam["target_points"]))))
    camera = {
        "width": width,
        "height": height,
        "fx": float(f),
        "fy": float(f),
        "position": position.tolist(),
        "target": [0.0, 0.0, 0.0],
        "up": list(up),
        "stride": stride,
        "depth_noise": cam["depth_noise"],
        "dropout": cam["dropout"],
    }
    scenario = Scenario(
        name=f"sweep_{kind}{draw['points']}",
        object=obj,
        camera=camera,
        goal_translation=draw["goal_translation"],
        goal_rotation_rpy=turns_rpy(draw.get("goal_turn")),
        duration=draw["duration"],
        seed=draw["seed"],
        solver_tolerance=SOLVER_TOLERANCE,
    )
    effects = CellEffects(
        stream=draw["stream"],
        voxel_size=draw["voxel_size"],
        latency_ticks=draw["latency_ticks"],
        robot_lag=draw["robot_lag"],
        robot_gain=tuple(draw["robot_gain"]),
    )
    return scenario, effects


def turns_rpy(turns: list | None) -> list | None:
    """Rotation vectors (k, 3) as the scenario's goal.rotation_rpy (extrinsic x-y-z, rad)."""
    if not turns:
        return None
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(np.asarray(turns, float)).as_euler("xyz").tolist()
