"""RunHistory: the per-tick curves of one closed-loop run, in one place for every producer."""

from __future__ import annotations

from dataclasses import dataclass, field, fields


@dataclass
class RunHistory:
    """
    Per-tick curves of a run, read like a dict: history["true_cd_mm"].

    The sim loop fills every field; the demo over DDS and a bag's report fill the ones they can
    measure (the others stay empty).
    """

    t: list = field(default_factory=list)  # s since the run began
    stage: list = field(default_factory=list)  # stage of a staged task (0: the first)
    e_s: list = field(default_factory=list)  # ||e_s||, feature error
    z: list = field(default_factory=list)  # ||z||, filtered feature error
    cd_mm: list = field(default_factory=list)  # camera cloud's Chamfer distance to the goal
    true_cd_mm: list = field(default_factory=list)  # noise-free surface CD (simulation truth)
    node_cd_mm: list = field(default_factory=list)  # nearest-vertex CD of the mesh nodes (truth)
    e_x: list = field(default_factory=list)  # mesh error (m^2, summed over nodes)
    mesh_rms_mm: list = field(default_factory=list)  # rms node distance to the goal mesh
    e_d_mm: list = field(default_factory=list)  # largest grasp distance to its goal position
    turn_error_deg: list = field(default_factory=list)  # largest gripper turn from its goal's
    angular_speed: list = field(default_factory=list)  # rad/s, largest commanded angular speed
    speed: list = field(default_factory=list)  # m/s, largest commanded linear speed
    points: list = field(default_factory=list)  # points in the cloud
    holding: list = field(default_factory=list)  # why the tick held still ('' when moving)
    theta_min: list = field(default_factory=list)
    theta_max: list = field(default_factory=list)
    grasp: list = field(default_factory=list)  # (3k,) grasp positions, base frame (m)
    phase: list = field(default_factory=list)  # the law's phase

    def append(self, **values):
        """Add one tick's values (unknown names raise AttributeError)."""
        for name, value in values.items():
            getattr(self, name).append(value)

    def clear(self):
        for f in fields(self):
            getattr(self, f.name).clear()

    def __getitem__(self, name: str) -> list:
        return getattr(self, name)

    def __setitem__(self, name: str, values: list):
        if name not in self:
            raise KeyError(name)
        setattr(self, name, list(values))

    def __contains__(self, name) -> bool:
        return name in {f.name for f in fields(self)}

    def get(self, name: str, default=None):
        return getattr(self, name) if name in self else default

    def as_dict(self) -> dict:
        """Return the curves that were filled, for JSON."""
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name)}
