"""Robot models: load your arm as you have it (URDF, SDFormat, MJCF, xacro, model directives, or
a plant you built), with the per-joint data the planner needs.

Public names: :class:`Robot`, :func:`load_robot`, :data:`BUNDLED_MODELS`,
:func:`bundled_model_path`, :data:`FLOATING`.
"""

from drake_topt.robot._bundled import BUNDLED_MODELS, bundled_model_path
from drake_topt.robot._robot import FLOATING, OVERRIDES, Robot

__all__ = ["Robot", "load_robot", "BUNDLED_MODELS", "bundled_model_path", "FLOATING",
           "OVERRIDES"]


def load_robot(spec, **kwargs) -> Robot:
    """A robot from a bundled name (``"m16ib"``), a model file path, or a
    :class:`~drake_topt.robot_spec.RobotSpec`.

    Keywords are those of :meth:`Robot.from_file` (overrides, ``package_map``, ``base``, ...);
    for a ``RobotSpec`` they replace the spec's fields of the same name.

    Raises:
        ValueError: ``spec`` is neither a bundled name nor an existing file (the message lists
            the bundled names), or as :meth:`Robot.from_file`.
    """
    from pathlib import Path

    from drake_topt.robot_spec import RobotSpec

    if isinstance(spec, RobotSpec):
        return spec.build(**kwargs)
    if isinstance(spec, str) and spec in BUNDLED_MODELS and not Path(spec).is_file():
        return Robot.bundled(spec, **kwargs)
    if not isinstance(spec, (str, Path)):
        raise ValueError(f"robot spec must be a bundled name, a file path or a RobotSpec, got "
                         f"{type(spec).__name__}")
    path = Path(spec).expanduser()
    if not path.is_file():
        raise ValueError(f"robot {str(spec)!r} is neither a bundled model {sorted(BUNDLED_MODELS)} "
                         "nor an existing model file")
    return Robot.from_file(path, **kwargs)
