"""Making a model's text parseable without its folder, and dropping collision geometry that
Drake cannot use.

Drake 1.51 registers a collision ``Mesh`` with SceneGraph through its convex hull, and
``MakeConvexHull`` reads only ``.obj``, ``.vtk`` and ``.gltf`` files: a ``.stl`` or ``.dae``
collision mesh (common in published descriptions) makes parsing *with a SceneGraph* fail. Such
``<collision>`` elements are removed from the text (with a note naming link and file); visual
geometry is kept. A plant without SceneGraph (the one used for planning) registers no geometry
and parses the file unchanged.

The edits are textual (regular expressions over ``<collision>`` blocks and mesh file names), so
everything else in the file, ``drake:`` extensions included, reaches Drake byte for byte.
"""

import re
from pathlib import Path

__all__ = ["HULL_MESH_EXTENSIONS", "absolutize_mesh_paths", "drop_unusable_collisions",
           "has_unusable_collisions"]

#: Mesh file types Drake can take the convex hull of (collision role).
HULL_MESH_EXTENSIONS = (".obj", ".vtk", ".gltf")

_URDF_COLLISION = re.compile(r"<collision\b[^>]*?(?:/>|>.*?</collision\s*>)", re.S)
_URDF_MESH = re.compile(r"(<mesh\b[^>]*?\bfilename\s*=\s*)([\"'])(.*?)\2", re.S)
_SDF_URI = re.compile(r"(<uri>\s*)(.*?)(\s*</uri>)", re.S)
_SDF_LINK = re.compile(r"<link\b[^>]*?name\s*=\s*([\"'])(.*?)\1", re.S)
_URDF_LINK = _SDF_LINK


def _mesh_files(fmt: str, block: str) -> list[str]:
    if fmt == "urdf":
        return [m.group(3) for m in _URDF_MESH.finditer(block)]
    return [m.group(2) for m in _SDF_URI.finditer(block) if "<mesh" in block]


def _file_uri(folder: Path, uri: str) -> str:
    path = Path(uri) if Path(uri).is_absolute() else folder / uri
    return "file://" + str(path.resolve())


def absolutize_mesh_paths(fmt: str, text: str, folder: Path) -> str:
    """Rewrite relative (and bare absolute) mesh file names as ``file://`` URIs, so the text
    parses without its folder (Drake refuses plain paths in a string); ``package://`` and other
    URIs are left alone."""
    folder = Path(folder).resolve()
    if fmt == "urdf":
        return _URDF_MESH.sub(lambda m: m.group(1) + m.group(2) + (
            _file_uri(folder, m.group(3)) if "://" not in m.group(3) else m.group(3))
            + m.group(2), text)
    if fmt == "sdf":
        def fix(m):
            uri = m.group(2)
            if "://" not in uri and Path(uri).suffix:
                uri = _file_uri(folder, uri)
            return m.group(1) + uri + m.group(3)
        return _SDF_URI.sub(fix, text)
    return text


def _unusable(fmt: str, block: str) -> list[str]:
    return [f for f in _mesh_files(fmt, block)
            if Path(f.split("?")[0]).suffix.lower() not in HULL_MESH_EXTENSIONS]


def has_unusable_collisions(fmt: str, text: str) -> bool:
    """True if a ``<collision>`` element uses a mesh type Drake cannot take the hull of."""
    return fmt in ("urdf", "sdf") and any(_unusable(fmt, m.group(0))
                                          for m in _URDF_COLLISION.finditer(text))


def drop_unusable_collisions(fmt: str, text: str) -> tuple[str, list[str]]:
    """Remove the ``<collision>`` elements whose mesh Drake cannot use.

    Returns:
        the new text and one note per removed element (``"link 'l1': meshes/l1.stl"``).
    """
    if fmt not in ("urdf", "sdf"):
        return text, []
    notes = []
    links = [(m.start(), m.group(2)) for m in _URDF_LINK.finditer(text)]

    def link_at(position):
        name = "?"
        for start, link in links:
            if start > position:
                break
            name = link
        return name

    def drop(m):
        bad = _unusable(fmt, m.group(0))
        if not bad:
            return m.group(0)
        notes.append(f"link {link_at(m.start())!r}: {', '.join(bad)}")
        return ""

    return _URDF_COLLISION.sub(drop, text), notes
