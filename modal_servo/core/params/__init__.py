"""
The parameters, at the bottom of the package: their table, and the files that hold them.

schema: every parameter's name, default, range and description (PARAMETERS, DEFAULTS; the
segmenter's SEGMENTER_PARAMETERS, SEGMENTER_DEFAULTS), and validate() / validate_segmenter(),
which check a set of values against them. files: config_dir(), load_yaml() and
dump_yaml() for ROS params files.
"""

from .files import (
    LEGACY_NODE_NAME,
    NODE_NAME,
    config_dir,
    dump_yaml,
    load_yaml,
    named_yaml,
    servo_yaml,
)
from .schema import (
    ARM_NAME,
    DEFAULTS,
    PARAMETER_TABLE,
    PARAMETERS,
    SEGMENTER_DEFAULTS,
    SEGMENTER_PARAMETERS,
    ConfigError,
    Param,
    flatten,
    validate,
    validate_segmenter,
)

__all__ = [
    "ARM_NAME",
    "DEFAULTS",
    "LEGACY_NODE_NAME",
    "NODE_NAME",
    "PARAMETERS",
    "PARAMETER_TABLE",
    "SEGMENTER_DEFAULTS",
    "SEGMENTER_PARAMETERS",
    "ConfigError",
    "Param",
    "config_dir",
    "dump_yaml",
    "flatten",
    "load_yaml",
    "named_yaml",
    "servo_yaml",
    "validate",
    "validate_segmenter",
]
