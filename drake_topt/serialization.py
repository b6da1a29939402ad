"""Helpers for the project's files: JSON of result records, YAML of problem and tasks files
(one-line errors naming the line and the key).

The helpers every writer and loader of the package shares, under public names: :func:`json_default`
and :func:`json_text` (numpy arrays and scalars to JSON), :func:`check_unique_keys` and
:class:`DuplicateKeyError` (YAML forbids a key given twice; PyYAML and Drake's loader keep the
last value), :func:`yaml_error_text`.
"""

from __future__ import annotations

import functools
import json

import numpy as np

__all__ = ["json_default", "json_text", "check_unique_keys", "DuplicateKeyError",
           "yaml_error_text"]


def json_default(x):
    """The JSON form of what ``json`` cannot write itself: numpy arrays as lists, numpy
    scalars as numbers, anything else as its ``str``."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.bool_):
        return bool(x)
    return str(x)


def json_text(data) -> str:
    """``data`` as indented JSON text with a final newline (numpy values by :func:`json_default`)."""
    return json.dumps(data, indent=2, default=json_default) + "\n"


def yaml_error_text(e) -> str:
    """One line for a ``yaml.YAMLError``: where (line, column) and what."""
    mark = getattr(e, "problem_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    what = getattr(e, "problem", None) or str(e).splitlines()[0]
    context = getattr(e, "context_mark", None)
    if context is not None and getattr(e, "context", None):
        what += f", {e.context} at line {context.line + 1}"
    return f"{where}malformed YAML ({what})"


class DuplicateKeyError(ValueError):
    """A YAML mapping gives one key twice (YAML forbids it; PyYAML and Drake's loader keep the
    last value). ``key`` and ``lines`` (1-based, the first and the repeated one)."""

    def __init__(self, key, lines):
        self.key, self.lines = key, tuple(lines)
        where = (f"lines {lines[0]} and {lines[1]}" if lines[0] != lines[1] else
                 f"both on line {lines[0]}")
        super().__init__(f"key {key!r} is given twice ({where})")


@functools.cache
def _unique_key_loader():
    """A ``yaml.SafeLoader`` subclass that refuses a mapping with a key given twice
    (:class:`DuplicateKeyError`), at every nesting level: in tagged values (Drake's
    ``!LinearRamp {...}``, read as plain data), sequences and merged mappings (``<<: *anchor``,
    whose keys a mapping may override: only each mapping's own keys must be unique)."""
    import yaml

    merge_tag = "tag:yaml.org,2002:merge"

    class UniqueKeyLoader(yaml.SafeLoader):
        def __init__(self, stream):
            super().__init__(stream)
            self._checked = set()  # ids of the mapping nodes whose own keys were checked

        def _check_keys(self, node):
            # Before flatten_mapping, which puts the pairs of merged mappings into node.value.
            if not isinstance(node, yaml.MappingNode) or id(node) in self._checked:
                return
            self._checked.add(id(node))
            lines = {}
            for key_node, _ in node.value:
                if key_node.tag == merge_tag:
                    continue
                key = self.construct_object(key_node, deep=True)
                line = key_node.start_mark.line + 1
                try:
                    hash(key)
                except TypeError:  # an unhashable key: construct_mapping refuses it
                    continue
                if key in lines:
                    raise DuplicateKeyError(key, (lines[key], line))
                lines[key] = line

        def construct_mapping(self, node, deep=False):
            self._check_keys(node)
            return super().construct_mapping(node, deep=deep)

        def flatten_mapping(self, node):
            self._check_keys(node)  # a merged mapping not constructed on its own
            super().flatten_mapping(node)

    def tagged(loader, tag, node):  # Drake's variant tags (!LinearRamp, ...) as plain data
        if isinstance(node, yaml.MappingNode):
            return loader.construct_mapping(node, deep=True)
        if isinstance(node, yaml.SequenceNode):
            return loader.construct_sequence(node, deep=True)
        return loader.construct_scalar(node)

    UniqueKeyLoader.add_multi_constructor("", tagged)
    return UniqueKeyLoader


def check_unique_keys(text) -> None:
    """Refuse YAML ``text`` in which a mapping, at any level, gives a key twice.

    Raises:
        DuplicateKeyError: names the key and its two lines.
        yaml.YAMLError: malformed YAML.
    """
    import yaml

    yaml.load(text, Loader=_unique_key_loader())  # noqa: S506 (a SafeLoader)
