"""Parameter files: the package's config/ folder, and ROS params YAML read and written."""

from __future__ import annotations

from pathlib import Path

from .schema import ConfigError, flatten

NODE_NAME = "modal_servo"  # the servo node's ROS name (MoveIt Servo's node is servo_node)
LEGACY_NODE_NAME = "servo_node"  # its name before 0.2, still read in parameter files


def config_dir() -> Path:
    """
    Return the package's config/ folder.

    That of the source checkout this module is in, else the share folder the ament index gives
    (a colcon install: install/modal_servo/share/modal_servo), else share/modal_servo under this
    Python's prefix (a pip install).
    """
    import sys

    def ament_share():
        try:
            from ament_index_python.packages import get_package_share_directory

            return Path(get_package_share_directory("modal_servo")) / "config"
        except (ImportError, LookupError, OSError):  # no index, not in it, AMENT_PREFIX_PATH unset
            return None

    candidates = []
    for where in (
        lambda: Path(__file__).resolve().parents[3] / "config",
        ament_share,
        lambda: Path(sys.prefix) / "share" / "modal_servo" / "config",
    ):
        c = where()
        if c is not None and (c / "servo.yaml").is_file():
            return c
        candidates.append(c or "the ament index")
    raise FileNotFoundError(
        "modal_servo config/ not found: looked in "
        + ", ".join(str(c) for c in candidates)
        + " (source the workspace's install/setup.bash after colcon build)"
    )


def dump_yaml(values: dict, node_name: str = NODE_NAME) -> str:
    """Write flat values as a ROS params file (nested maps)."""
    import yaml

    tree: dict = {}
    for name, value in values.items():
        *groups, leaf = name.split(".")
        d = tree
        for g in groups:
            d = d.setdefault(g, {})
        d[leaf] = value

    class Dumper(yaml.SafeDumper):
        pass

    Dumper.add_representer(
        list, lambda d, v: d.represent_sequence("tag:yaml.org,2002:seq", v, flow_style=True)
    )
    return yaml.dump({node_name: {"ros__parameters": tree}}, Dumper=Dumper, sort_keys=False)


def load_yaml(path, node_name: str = NODE_NAME) -> dict:
    """
    Flat parameter values from a ROS params file (`node: ros__parameters: ...`) or a plain map.

    The node key may also be the name before 0.2 (servo_node) or /**.
    """
    import yaml

    try:
        with open(path) as fh:
            doc = yaml.safe_load(fh) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: expected a map at the top level")
    for key in (node_name, f"/{node_name}", LEGACY_NODE_NAME, f"/{LEGACY_NODE_NAME}", "/**"):
        if isinstance(doc.get(key), dict) and "ros__parameters" in doc[key]:
            doc = doc[key]["ros__parameters"]
            break
    return flatten(doc)
