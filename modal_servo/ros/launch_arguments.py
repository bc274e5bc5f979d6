"""
What `servo.launch.py`'s arguments override in the params file: only the arguments a user gave.

A launch argument left at its default (empty) leaves the params file's value alone, so that a YAML
with `frames.source: tf` or `twist_stamped: true` is obeyed. Kept out of the launch file, which
`ros2 launch` alone can run, so that it is tested as a plain function.
"""

from __future__ import annotations

import re

# launch argument -> (servo parameter, choices or None); an empty value: not given
OVERRIDES = {
    "base_frame": ("frames.base_frame", None),
    "camera_frame": ("frames.camera_frame", None),
    "frames_source": ("frames.source", ("parameter", "tf")),
    "twist_stamped": ("twist_stamped", ("true", "false")),
    "use_sim_time": ("use_sim_time", ("true", "false")),
    "camera_to_base": ("frames.camera_to_base", None),
}
# the parameters a segmenter started beside the servo takes from the same arguments
SEGMENTER_SHARED = ("frames.base_frame", "frames.camera_frame", "frames.camera_to_base",
                    "frames.source", "use_sim_time")


def launch_overrides(given: dict) -> dict:
    """
    Return the servo parameters set by the launch arguments `given` (name -> text) a user gave.

    Empty values are not given. Raises ValueError naming the argument for a value it cannot take.
    """
    out = {}
    for name, (parameter, choices) in OVERRIDES.items():
        text = str(given.get(name, "")).strip()
        if not text:
            continue
        if choices is not None and text.lower() not in choices:
            raise ValueError(f"launch argument {name}:={text!r}: expected one of {list(choices)}")
        if name == "camera_to_base":
            try:
                pose = [float(v) for v in text.replace(",", " ").split()]
            except ValueError:
                pose = []
            if len(pose) != 7:
                raise ValueError(f"launch argument camera_to_base: expected 'x y z qx qy qz qw', "
                                 f"got {text!r}")
            out[parameter] = pose
        elif choices == ("true", "false"):
            out[parameter] = text.lower() == "true"
        else:
            out[parameter] = text
    return out


def arm_remappings(given: dict) -> tuple[list | None, list]:
    """
    Return (manipulators or None, servo_node's remappings of ee_pose and twist_cmd).

    With manipulators:='left right', ee_pose and twist_cmd may each list one topic per arm, in
    that order ('/left/tool_pose /right/tool_pose'); a single name, or the default, keeps each
    arm's own <name>/ee_pose and <name>/twist_cmd. Raises ValueError naming the argument.
    """
    names = str(given.get("manipulators", "")).replace(",", " ").split()
    topics = {key: str(given.get(key, key)).replace(",", " ").split() or [key]
              for key in ("ee_pose", "twist_cmd")}
    if not names:
        return None, [(key, value[0]) for key, value in topics.items()]
    from ..core.params import ARM_NAME

    bad = [n for n in names if not re.fullmatch(ARM_NAME, n)]
    if bad or len(set(names)) != len(names):
        raise ValueError(f"launch argument manipulators:={given['manipulators']!r}: distinct "
                         f"names of letters, digits and _ expected")
    remappings = []
    for key, value in topics.items():
        if value == [key]:  # the default: each arm's own topics
            continue
        if len(value) != len(names):
            raise ValueError(f"launch argument {key}: {len(value)} topics for the "
                             f"{len(names)} manipulators {names}")
        remappings += [(f"{name}/{key}", topic) for name, topic in zip(names, value)]
    return names, remappings


def base_frame(given: dict, params_file: str) -> str:
    """Return the base frame the servo will use: the launch argument, else the params file's."""
    from pathlib import Path

    from ..core.params import PARAMETER_TABLE, load_yaml

    if str(given.get("base_frame", "")).strip():
        return str(given["base_frame"]).strip()
    if Path(params_file).is_file():
        return str(load_yaml(params_file).get("frames.base_frame",
                                              PARAMETER_TABLE["frames.base_frame"].default))
    return PARAMETER_TABLE["frames.base_frame"].default
