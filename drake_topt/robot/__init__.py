"""Robot models: load your arm as you have it (URDF, SDFormat, MJCF, xacro, model directives, or
a plant you built), with the per-joint data the planner needs.

Public names: :class:`Robot`, :func:`load_robot`, :data:`BUNDLED_MODELS`,
:func:`bundled_model_path`, :func:`resolve_model`, :data:`FLOATING`, :class:`RobotSpec`.
"""

from pathlib import Path

from drake_topt.robot._bundled import BUNDLED_MODELS, bundled_model_path, resolve_model
from drake_topt.robot._robot import FLOATING, OVERRIDES, Robot
from drake_topt.robot._spec import RobotSpec, robot_spec

__all__ = ["Robot", "load_robot", "BUNDLED_MODELS", "bundled_model_path", "resolve_model",
           "FLOATING", "OVERRIDES", "RobotSpec", "robot_spec"]


def load_robot(spec, **kwargs) -> Robot:
    """A robot from a bundled name (``"m16ib"``), a model file path, or a
    :class:`~drake_topt.robot_spec.RobotSpec`.

    Keywords are those of :meth:`Robot.from_file` (overrides, ``package_map``, ``base``, ...);
    for a ``RobotSpec`` they replace the spec's fields of the same name.

    Raises:
        ValueError: ``spec`` is neither a bundled name nor an existing file (the message lists
            the bundled names), or as :meth:`Robot.from_file`.
    """
    if isinstance(spec, RobotSpec):
        return spec.build(**kwargs)
    if not isinstance(spec, (str, Path)):
        raise ValueError(f"robot spec must be a bundled name, a file path or a RobotSpec, got "
                         f"{type(spec).__name__}")
    return Robot.from_file(resolve_model(spec), **kwargs)
