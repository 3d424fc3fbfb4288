"""The config file: typed models (:mod:`.schema`) and loading (:mod:`.loader`).

``load_config(path, overrides)`` gives a :class:`Config` in library units (mm, rad, s),
or raises :class:`~screwerr.errors.ConfigError` naming the file, key path and line.
"""

from screwerr.config.loader import (apply_overrides, config_json_schema, load_config, parse_override,
                     read_yaml, validate_config)
from screwerr.config.schema import (ActuationTolerance, ClearanceTolerance, Cloud, Config, DHTolerance,
                     FileTrajectory, HoleDeviations, Joint, JointLinear, JointWaypoints,
                     Mechanism, Output, Placement, Sampling, SerialMechanism,
                     ShaftDeviations, Tolerance, ToleranceValue, Trajectory, TwistTolerance,
                     Units, resolve_tolerance_value)

__all__ = [
    "load_config", "validate_config", "apply_overrides", "parse_override", "read_yaml",
    "config_json_schema",
    "Config", "Units", "Placement", "Joint", "SerialMechanism", "Mechanism",
    "Tolerance", "DHTolerance", "TwistTolerance", "ClearanceTolerance",
    "ActuationTolerance", "HoleDeviations", "ShaftDeviations", "ToleranceValue",
    "resolve_tolerance_value", "Trajectory", "JointWaypoints", "JointLinear",
    "FileTrajectory", "Sampling", "Output", "Cloud",
]
