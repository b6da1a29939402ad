"""Package maps: where ``package://name/...`` URIs of a model point.

Drake's :class:`~pydrake.multibody.parsing.PackageMap` is filled, in this order (the first source
to name a package wins):

1. the caller's ``package_map`` (a ``PackageMap`` or a dict ``name -> folder``);
2. the ``package.xml`` files in the model's folder and every folder above it (the ROS layout
   ``my_robot_description/{package.xml, urdf/, meshes/}``). Drake 1.51 no longer has
   ``PackageMap.PopulateUpstreamToDrake``; this walks up the same way, to the file-system root;
3. every package below each folder of the ``ROS_PACKAGE_PATH`` environment variable (Drake's
   ``PopulateFromRosPackagePath`` semantics, but without overriding 1 and 2).

The result is kept as a plain dict (name -> absolute folder) so that a robot can be pickled and
rebuilt elsewhere with the same packages.
"""

import os
import xml.etree.ElementTree as ET
from pathlib import Path

__all__ = ["collect_packages", "apply_packages"]


def _package_name(package_xml: Path) -> str | None:
    try:
        name = ET.parse(package_xml).getroot().findtext("name")
    except (ET.ParseError, OSError):
        return None
    return name.strip() if name else None


def _user_packages(package_map) -> dict[str, str]:
    from pydrake.multibody.parsing import PackageMap

    if package_map is None:
        return {}
    if isinstance(package_map, PackageMap):
        return {name: package_map.GetPath(name) for name in package_map.GetPackageNames()
                if name not in ("drake", "drake_models")}
    if not isinstance(package_map, dict):
        raise ValueError("package_map must be a pydrake PackageMap or a dict from package name to "
                         f"folder, got {type(package_map).__name__}")
    out = {}
    for name, folder in package_map.items():
        path = Path(folder).expanduser()
        if not isinstance(name, str) or not name:
            raise ValueError(f"package_map: package names must be non-empty strings, got {name!r}")
        if not path.is_dir():
            raise ValueError(f"package_map[{name!r}]: folder not found: {path}")
        out[name] = str(path.resolve())
    return out


def _upstream_packages(model_file: Path) -> dict[str, str]:
    out = {}
    for folder in model_file.resolve().parents:
        package_xml = folder / "package.xml"
        if package_xml.is_file():
            name = _package_name(package_xml)
            if name and name not in out:
                out[name] = str(folder)
    return out


def _ros_packages() -> dict[str, str]:
    from pydrake.multibody.parsing import PackageMap

    out = {}
    for entry in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if not entry or not Path(entry).is_dir():
            continue
        found = PackageMap.MakeEmpty()
        found.PopulateFromFolder(entry)
        for name in found.GetPackageNames():
            out.setdefault(name, found.GetPath(name))
    return out


def collect_packages(package_map=None, *, model_file=None, search_upstream: bool = True,
                     ros_package_path: bool = True) -> dict[str, str]:
    """The packages a model may refer to, as ``{name: absolute folder}`` (see the module doc).

    Args:
        package_map: a ``PackageMap`` or dict ``name -> folder`` given by the caller (wins).
        model_file: the model's path; the ``package.xml`` files above it are added.
        search_upstream, ros_package_path: whether to use sources 2 and 3.

    Raises:
        ValueError: ``package_map`` is of the wrong type or names a folder that does not exist.
    """
    packages = {}
    sources = [_user_packages(package_map)]
    if search_upstream and model_file is not None:
        sources.append(_upstream_packages(Path(model_file)))
    if ros_package_path:
        sources.append(_ros_packages())
    for source in sources:
        for name, folder in source.items():
            packages.setdefault(name, folder)
    return packages


def apply_packages(parser, packages: dict[str, str]) -> None:
    """Add ``packages`` to a Drake ``Parser``'s package map (names it already knows are kept)."""
    package_map = parser.package_map()
    for name, folder in packages.items():
        if not package_map.Contains(name):
            package_map.Add(name, folder)
