"""Expanding ``.xacro`` files with the PyPI ``xacro`` package (``pip install drake_topt[xacro]``).

``$(find pkg)`` is resolved from the same package map as ``package://pkg`` URIs (the caller's map,
``package.xml`` files above the model, ``ROS_PACKAGE_PATH``), so no ROS installation is needed.
"""

import contextlib
from pathlib import Path

__all__ = ["expand_xacro", "XACRO_MISSING"]

XACRO_MISSING = ("expanding a .xacro file needs the optional 'xacro' package: "
                 "pip install drake_topt[xacro]  (or: pip install xacro)")


@contextlib.contextmanager
def _find_from(packages: dict):
    import xacro.substitution_args as substitution_args

    original = substitution_args._eval_find

    def find(package):
        if package in packages:
            return packages[package]
        try:
            return original(package)
        except Exception:  # ament_index_python missing or package unknown
            raise ValueError(f"xacro: $(find {package}): unknown package; add it with "
                             f"package_map={{{package!r}: '/path/to/{package}'}}, a package.xml, or "
                             "ROS_PACKAGE_PATH") from None

    substitution_args._eval_find = find
    try:
        yield
    finally:
        substitution_args._eval_find = original


def expand_xacro(path, *, packages: dict | None = None, mappings: dict | None = None) -> str:
    """The URDF text a ``.xacro`` file expands to.

    Args:
        path: the ``.xacro`` file.
        packages: ``{name: folder}`` for ``$(find name)``.
        mappings: xacro arguments, ``{name: value}`` (as ``name:=value`` on the command line).

    Raises:
        ImportError: the ``xacro`` package is not installed (the message names the extra).
        ValueError: xacro failed on the file (its message is included).
    """
    try:
        import xacro
    except ImportError:
        raise ImportError(XACRO_MISSING) from None
    path = Path(path)
    try:
        with _find_from(dict(packages or {})):
            document = xacro.process_file(str(path), mappings=dict(mappings or {}))
    except ValueError:
        raise
    except Exception as e:  # xacro raises its own XacroException and plain errors
        raise ValueError(f"xacro failed on {path}: {type(e).__name__}: {e}") from None
    return document.toprettyxml(indent="  ")
