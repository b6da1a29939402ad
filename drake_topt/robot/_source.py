"""Where a robot's model comes from, and how to add it to a plant again.

A :class:`ModelSource` is a small picklable record (file path, format, packages, and the text for
the formats that are parsed as text: URDF strings and expanded xacro). ``add_to(plant)`` parses it
into an unfinalized plant; the planning plant and every plant built later for simulation or
visualization come from the same record, so they are the same model.
"""

import dataclasses
import logging
import re
from pathlib import Path

from drake_topt.robot._file_data import JointFileData, read_file_data
from drake_topt.robot._geometry import (absolutize_mesh_paths, drop_unusable_collisions,
                                        has_unusable_collisions)
from drake_topt.robot._packages import apply_packages

__all__ = ["ModelSource", "model_format"]

_log = logging.getLogger("drake_topt.robot")

#: File endings and the format they are parsed as.
_SUFFIXES = {".urdf": "urdf", ".sdf": "sdf", ".xml": "mjcf", ".xacro": "xacro",
             ".dmd.yaml": "dmd"}

#: Drake warnings about values this package reads itself (see _file_data): dropped while parsing.
_HANDLED_WARNINGS = ("'friction' attribute", "'frictionloss' found in a 'joint' tag",
                     "'actuatorfrcrange' found in a 'joint' tag",
                     "contains a mechanicalReduction element")


#: Parser.AddModelsFromString file types.
_TEXT_TYPES = {"urdf": "urdf", "sdf": "sdf", "mjcf": "xml"}


def model_format(path: Path) -> str:
    """``urdf``, ``sdf``, ``mjcf``, ``xacro`` or ``dmd`` from a file name.

    Raises:
        ValueError: the ending is none of ``.urdf .sdf .xml .xacro .dmd.yaml``.
    """
    name = path.name.lower()
    for suffix, fmt in sorted(_SUFFIXES.items(), key=lambda kv: -len(kv[0])):
        if name.endswith(suffix):
            return fmt
    raise ValueError(f"model file {path}: unknown format; use .urdf, .sdf, .xml (MJCF), .xacro or "
                     ".dmd.yaml (Drake model directives)")


class ParserMessages:
    """Drake's parser warnings, collected instead of printed (a ``logging`` filter on the
    ``drake`` logger while a model is parsed): ``robot.notes`` lists each kind once with its
    count; they are logged to ``drake_topt.robot`` at INFO (``logging.basicConfig(level=
    logging.INFO)`` shows them). Warnings about values this package reads itself are dropped."""

    _WHERE = re.compile(r"^.*?:(\d+): (?:warning|error): ")

    def __init__(self):
        self.records = []

    def filter(self, record) -> bool:
        message = record.getMessage()
        if not any(text in message for text in _HANDLED_WARNINGS):
            self.records.append(message)
        return False

    def kinds(self) -> list[str]:
        """One line per kind of message: the text without its file, with a count and lines."""
        kinds = {}
        for message in self.records:
            match = self._WHERE.match(message)
            text = message[match.end():] if match else message
            kinds.setdefault(text.strip(), []).append(match.group(1) if match else None)
        out = []
        for text, lines in kinds.items():
            where = [line for line in lines if line]
            at = (f" (lines {', '.join(where[:6])}{', ...' if len(where) > 6 else ''})"
                  if where else "")
            count = f"{len(lines)} x " if len(lines) > 1 else ""
            out.append(f"Drake's parser: {count}{text}{at}")
        return out


@dataclasses.dataclass(frozen=True)
class ModelSource:
    """A model to parse (see the module docstring).

    Attributes:
        fmt: ``urdf``, ``sdf``, ``mjcf``, ``dmd`` or ``function``.
        path: the file (absolute), or ``""`` for text and functions.
        text: the model text when it is parsed as text (URDF string, expanded xacro).
        packages: ``{package name: folder}`` added to the parser's package map.
        add_model: for ``function``: a callable ``add_model(plant)`` that adds the model to an
            unfinalized plant and returns its model instances (or None: every instance added).
        description: for messages and ``repr``.
    """

    fmt: str
    path: str = ""
    text: str = ""
    packages: dict = dataclasses.field(default_factory=dict)
    add_model: object = None
    description: str = ""

    @property
    def folder(self) -> Path | None:
        return Path(self.path).parent if self.path else None

    # ------------------------------------------------------------------ file data
    def file_data(self) -> dict:
        """``{model instance name or "": JointFileData}`` ("" applies to every instance)."""
        if self.fmt == "function":
            return {"": JointFileData()}
        if self.fmt == "dmd":
            return self._directives_data()
        text = self.text or Path(self.path).read_text()
        return {"": read_file_data(text, self.fmt, self.description)}

    def _package_map(self):
        from pydrake.multibody.parsing import PackageMap

        package_map = PackageMap()
        for name, folder in self.packages.items():
            if not package_map.Contains(name):
                package_map.Add(name, folder)
        return package_map

    def _flat_directives(self):
        """The directives with every ``add_directives`` expanded, and each ``add_model`` file
        resolved: ``(directives, [(add_model, Path)])``."""
        from pydrake.multibody.parsing import FlattenModelDirectives, LoadModelDirectives

        package_map = self._package_map()
        try:
            flat = FlattenModelDirectives(LoadModelDirectives(self.path), package_map)
            models = [(d.add_model, Path(package_map.ResolveUrl(d.add_model.file)))
                      for d in flat.directives if d.add_model is not None]
        except RuntimeError as e:
            raise ValueError(f"malformed model directives {self.path}: {e}") from None
        return flat, models

    def _directives_data(self) -> dict:
        out = {}
        for add_model, path in self._flat_directives()[1]:
            fmt = model_format(path)
            if fmt in ("urdf", "sdf", "mjcf"):
                out[add_model.name] = read_file_data(path.read_text(), fmt, str(path))
        return out

    # ------------------------------------------------------------------ parsing
    def add_to(self, plant, *, scene_graph: bool = False,
               messages: "ParserMessages | None" = None) -> tuple[list, list[str]]:
        """Parse the model into the unfinalized ``plant``.

        Args:
            scene_graph: the plant is registered with a SceneGraph, so geometry is registered
                too and collision meshes Drake cannot use are dropped first.
            messages: collects Drake's parser warnings (else they are dropped).

        Returns:
            the model instances added, and notes on dropped collision geometry.

        Raises:
            ValueError: the parser failed (its message included).
        """
        from pydrake.multibody.parsing import Parser

        if self.fmt == "function":
            before = set(range(plant.num_model_instances()))
            instances = self.add_model(plant)
            if instances is None:
                from pydrake.multibody.tree import ModelInstanceIndex

                instances = [ModelInstanceIndex(i) for i in range(plant.num_model_instances())
                             if i not in before]
            return list(instances), []
        parser = Parser(plant)
        apply_packages(parser, self.packages)
        drake_logger = logging.getLogger("drake")
        capture = messages if messages is not None else ParserMessages()
        drake_logger.addFilter(capture)
        notes = []
        try:
            if self.text:
                text = self.text
                if self.folder is not None:
                    text = absolutize_mesh_paths(self.fmt, text, self.folder)
                if scene_graph:
                    text, notes = drop_unusable_collisions(self.fmt, text)
                instances = parser.AddModelsFromString(text, _TEXT_TYPES[self.fmt])
            elif scene_graph and self.fmt == "dmd":
                instances, notes = self._add_directives(parser)
            elif scene_graph and has_unusable_collisions(self.fmt, Path(self.path).read_text()):
                text = absolutize_mesh_paths(self.fmt, Path(self.path).read_text(), self.folder)
                text, notes = drop_unusable_collisions(self.fmt, text)
                instances = parser.AddModelsFromString(text, _TEXT_TYPES[self.fmt])
            else:
                instances = parser.AddModels(self.path)
        except RuntimeError as e:
            hint = ""
            if "MakeConvexHull" in str(e) or "only supports mesh files in .obj" in str(e):
                hint = (" (Drake's MJCF parser takes .obj meshes only, for geometry and for the "
                        "inertia it derives from geoms: convert the meshes to .obj)")
            raise ValueError(f"Drake could not parse {self.description}: {e}{hint}") from None
        finally:
            drake_logger.removeFilter(capture)
        if notes:
            _log.warning("%s: dropped %d collision geometries Drake cannot use (it takes convex "
                         "hulls of .obj/.vtk/.gltf meshes only): %s", self.description,
                         len(notes), "; ".join(notes))
        return list(instances), notes

    def _add_directives(self, parser) -> tuple[list, list[str]]:
        """Directives into a SceneGraph plant: models with collision meshes Drake cannot use are
        rewritten (relative URIs made absolute, those collisions removed) into temporary files
        that the directives then point to."""
        import tempfile

        from pydrake.multibody.parsing import ProcessModelDirectives

        flat, models = self._flat_directives()
        notes = []
        with tempfile.TemporaryDirectory(prefix="drake_topt_") as scratch:
            for k, (add_model, path) in enumerate(models):
                fmt = model_format(path)
                text = path.read_text() if fmt in ("urdf", "sdf") else ""
                if not (text and has_unusable_collisions(fmt, text)):
                    continue
                text, dropped = drop_unusable_collisions(
                    fmt, absolutize_mesh_paths(fmt, text, path.parent))
                notes.extend(f"model {add_model.name!r}: {d}" for d in dropped)
                rewritten = Path(scratch) / f"{k}_{path.name}"
                rewritten.write_text(text)
                add_model.file = "file://" + str(rewritten)
            infos = ProcessModelDirectives(flat, parser)
        return [info.model_instance for info in infos], notes
