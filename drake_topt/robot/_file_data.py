"""What a model file says that Drake's parsers do not carry into the plant.

Measured with Drake 1.51.1 (and tested in ``tests/robot/test_robot_loading.py``):

====================  ==========================================  ================================
format                Drake reads                                  read here
====================  ==========================================  ================================
URDF                  ``<dynamics damping>``, ``<limit effort>``   ``<dynamics friction>`` (Coulomb,
                      *only* through a ``<transmission>``, and     ignored by Drake with a warning);
                      not when ``effort="0"``; ``<mimic>`` as a    ``<limit effort>`` of joints with
                      coupler constraint; ``drake:gear_ratio``     no transmission; ``<mimic>``;
                      (not ``<mechanicalReduction>``: a warning)   ``<mechanicalReduction>`` as the
                                                                   gear ratio (no drake:gear_ratio)
SDFormat              ``<dynamics><damping>``, ``<limit>           ``<dynamics><friction>`` (Coulomb,
                      <effort>`` (an actuator per joint, with      silently ignored by Drake);
                      an infinite limit when none is given)        ``<limit><effort>``; ``<mimic>``
MJCF                  joint ``damping``; ``<motor>`` as an         ``frictionloss`` (Coulomb, ignored
                      actuator with gear ratio ``gear``, rotor     with a warning); ``armature`` of
                      inertia ``armature / gear^2`` and effort     joints without a motor (silently
                      limit ``ctrlrange`` (motor side)             ignored by Drake); the link-side
                                                                   torque limit ``gear * ctrlrange``
                                                                   clipped to ``forcerange`` and the
                                                                   joint's ``actuatorfrcrange``;
                                                                   ``<equality><joint>`` (ignored
                                                                   by Drake with a warning)
====================  ==========================================  ================================

MJCF semantics: the joint torque of a ``<motor>`` is ``gear * ctrl``, and ``armature`` is the
reflected rotor inertia (link side). Drake's reading of a motor (gear ratio ``gear``, ``J_m r^2 =
armature``) agrees with that and is kept; the robot's link-side torque limit is ``gear * ctrl``
(so its motor-side limit is the ``ctrlrange``). A joint with ``armature`` and no motor gets gear
ratio 1 and rotor inertia ``armature``. Default classes (``<default class=...>``,
``childclass``) are followed.
"""

import dataclasses
import math
import re
import xml.etree.ElementTree as ET

__all__ = ["JointFileData", "read_file_data", "xml_root"]


@dataclasses.dataclass
class JointFileData:
    """Per-joint data of one model file, keyed by the joint's name in the file.

    Attributes:
        coulomb: Coulomb friction, N m (or N), link side.
        effort: torque limits ``(lower, upper)``, N m, link side; only joints whose file gives one
            (0 is kept, and means "none").
        rotor_inertia: kg m^2, with ``gear_ratio`` (MJCF: armature and 1).
        gear_ratio: motor angle per joint angle.
        couplings: human-readable descriptions of joints the file couples (mimic, equality).
        mimics: ``(follower, leader, multiplier, offset)`` of each ``<mimic>`` (each also in
            ``couplings``): a coupling the robot drops when it locks one of the two joints.
        reductions: ``{joint: r}`` from URDF ``<mechanicalReduction>`` (Drake ignores it) of
            transmissions without ``drake:gear_ratio``; applied as ``gear_ratio`` where no
            override is given.
        notes: what was not read (e.g. the files an SDFormat or MJCF ``<include>`` pulls in:
            their Coulomb friction needs the ``coulomb=`` override).
    """

    coulomb: dict = dataclasses.field(default_factory=dict)
    effort: dict = dataclasses.field(default_factory=dict)
    rotor_inertia: dict = dataclasses.field(default_factory=dict)
    gear_ratio: dict = dataclasses.field(default_factory=dict)
    couplings: list = dataclasses.field(default_factory=list)
    mimics: list = dataclasses.field(default_factory=list)
    reductions: dict = dataclasses.field(default_factory=dict)
    notes: list = dataclasses.field(default_factory=list)


_DRAKE_NS = 'xmlns:drake="http://drake.mit.edu"'


def xml_root(text: str, what: str) -> ET.Element:
    """Parse XML, tolerating the undeclared ``drake:`` prefix that Drake itself accepts."""
    try:
        return ET.fromstring(text)
    except ET.ParseError as first:
        if "drake:" in text and "xmlns:drake" not in text:
            patched = re.sub(r"<(robot|sdf|mujoco)(\s|>)", rf"<\1 {_DRAKE_NS}\2", text, count=1)
            try:
                return ET.fromstring(patched)
            except ET.ParseError:
                pass
        raise ValueError(f"malformed {what}: {first}") from None


def _number(text, what: str) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise ValueError(f"{what} is not a number: {text!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{what} must be finite, got {text!r}")
    return value


def _urdf(root: ET.Element, where: str) -> JointFileData:
    data = JointFileData()
    for joint in root.findall("joint"):
        name = joint.get("name")
        if name is None:
            continue
        dynamics = joint.find("dynamics")
        if dynamics is not None and dynamics.get("friction") is not None:
            data.coulomb[name] = _number(dynamics.get("friction"),
                                         f"{where}: joint {name!r} <dynamics friction>")
        limit = joint.find("limit")
        if limit is not None and limit.get("effort") is not None:
            effort = abs(_number(limit.get("effort"), f"{where}: joint {name!r} <limit effort>"))
            data.effort[name] = (-effort, effort)
        mimic = joint.find("mimic")
        if mimic is not None:
            data.couplings.append(f"joint {name!r} mimics joint {mimic.get('joint')!r} (<mimic>)")
            data.mimics.append(_mimic(name, mimic, where))
    _urdf_reductions(root, where, data)
    return data


def _mimic(name: str, element: ET.Element, where: str) -> tuple:
    """``(follower, leader, multiplier, offset)`` of a ``<mimic>`` (URDF attributes; SDFormat
    ``<multiplier>``, ``<offset>`` children), q_follower = multiplier q_leader + offset."""
    values = []
    for key, default in (("multiplier", 1.0), ("offset", 0.0)):
        text = element.get(key, element.findtext(key))
        values.append(default if text is None else _number(text, f"{where}: joint {name!r} "
                                                                 f"<mimic {key}>"))
    return (name, element.get("joint"), *values)


def _local(tag: str) -> str:
    return tag.rpartition("}")[2].rpartition(":")[2]


def _urdf_reductions(root: ET.Element, where: str, data: JointFileData) -> None:
    """``<transmission>`` gear data Drake does not read: ``<mechanicalReduction>`` (in
    ``<actuator>``, in ``<joint>`` or in the transmission itself) where the actuator has no
    ``drake:gear_ratio`` (which Drake reads, and which wins)."""
    for transmission in root.iter("transmission"):
        elements = list(transmission.iter())
        if any(_local(e.tag) == "gear_ratio" for e in elements):
            continue
        values = [e.text for e in elements if _local(e.tag) == "mechanicalReduction"]
        if not values:
            continue
        reduction = _number(values[0], f"{where}: transmission {transmission.get('name')!r} "
                                       "<mechanicalReduction>")
        joints = [j.get("name") for j in transmission.findall("joint") if j.get("name")]
        for joint in joints:
            if reduction > 0:
                data.reductions[joint] = reduction
            else:
                data.notes.append(f"{where}: joint {joint!r}: <mechanicalReduction> {reduction} "
                                  "is not > 0 and is not used as the gear ratio")


def _sdf(root: ET.Element, where: str) -> JointFileData:
    data = JointFileData()
    for joint in root.iter("joint"):
        name = joint.get("name")
        axis = joint.find("axis")
        if name is None or axis is None:
            continue
        friction = axis.findtext("dynamics/friction")
        if friction is not None:
            data.coulomb[name] = _number(friction, f"{where}: joint {name!r} <friction>")
        effort = axis.findtext("limit/effort")
        if effort is not None:
            value = _number(effort, f"{where}: joint {name!r} <effort>")
            if value >= 0:  # SDFormat: a negative effort means "unlimited"
                data.effort[name] = (-value, value)
        for mimic in joint.iter("mimic"):
            data.couplings.append(f"joint {name!r} mimics joint {mimic.get('joint')!r} "
                                  "(<mimic>)")
            data.mimics.append(_mimic(name, mimic, where))
    return data


class _MjcfDefaults:
    """MJCF default classes: ``class name -> (parent class, {tag: attributes})``."""

    def __init__(self, root: ET.Element):
        self.table = {}
        for top in root.findall("default"):
            self._walk(top, top.get("class", "main"), None)

    def _walk(self, node, name, parent):
        self.table[name] = (parent, {child.tag: dict(child.attrib) for child in node
                                     if child.tag != "default"})
        for child in node.findall("default"):
            self._walk(child, child.get("class"), name)

    def get(self, element: ET.Element, cls: str, tags, attribute: str):
        if element.get(attribute) is not None:
            return element.get(attribute)
        while cls is not None and cls in self.table:
            parent, attributes = self.table[cls]
            for tag in tags:
                if attribute in attributes.get(tag, {}):
                    return attributes[tag][attribute]
            cls = parent
        return None


def _floats(text, what):
    return [_number(x, what) for x in text.split()]


def _mjcf(root: ET.Element, where: str) -> JointFileData:
    data = JointFileData()
    defaults = _MjcfDefaults(root)
    joint_force_range = {}

    def walk(body, childclass):
        for element in body:
            if element.tag == "body":
                walk(element, element.get("childclass", childclass))
            elif element.tag == "joint" and element.get("name"):
                name = element.get("name")
                cls = element.get("class", childclass)
                friction = defaults.get(element, cls, ("joint",), "frictionloss")
                if friction is not None:
                    data.coulomb[name] = _number(friction, f"{where}: joint {name!r} frictionloss")
                armature = defaults.get(element, cls, ("joint",), "armature")
                if armature is not None:
                    data.rotor_inertia[name] = _number(armature,
                                                       f"{where}: joint {name!r} armature")
                    data.gear_ratio[name] = 1.0
                force = defaults.get(element, cls, ("joint",), "actuatorfrcrange")
                if force is not None:
                    joint_force_range[name] = _floats(force, f"{where}: joint {name!r} "
                                                      "actuatorfrcrange")

    for worldbody in root.findall("worldbody"):
        walk(worldbody, "main")
    for actuators in root.findall("actuator"):
        for motor in actuators:
            joint = motor.get("joint")
            if motor.tag != "motor" or joint is None:
                if motor.get("tendon") is not None:
                    data.couplings.append(f"actuator {motor.get('name')!r} drives tendon "
                                          f"{motor.get('tendon')!r}")
                continue
            cls = motor.get("class", "main")
            tags = ("motor", "general")
            gear = _floats(defaults.get(motor, cls, tags, "gear") or "1", f"{where}: motor gear")[0]
            # Drake reads a motor's gear as the gear ratio and the joint's armature as rotor
            # inertia armature / gear^2 (so J_m r^2 = armature): keep Drake's reading there.
            data.gear_ratio.pop(joint, None)
            data.rotor_inertia.pop(joint, None)
            band = [-math.inf, math.inf]
            ctrl = defaults.get(motor, cls, tags, "ctrlrange")
            if ctrl is not None and defaults.get(motor, cls, tags, "ctrllimited") != "false":
                lo, hi = sorted(gear * c for c in _floats(ctrl, f"{where}: motor ctrlrange"))
                band = [max(band[0], lo), min(band[1], hi)]
            force = defaults.get(motor, cls, tags, "forcerange")
            if force is not None and defaults.get(motor, cls, tags, "forcelimited") != "false":
                lo, hi = _floats(force, f"{where}: motor forcerange")
                band = [max(band[0], lo), min(band[1], hi)]
            if joint in joint_force_range:
                lo, hi = joint_force_range[joint]
                band = [max(band[0], lo), min(band[1], hi)]
            if math.isfinite(band[0]) and math.isfinite(band[1]):
                data.effort[joint] = tuple(band)
    for joint, band in joint_force_range.items():
        data.effort.setdefault(joint, tuple(band))
    for equality in root.findall("equality"):
        for element in equality:
            if element.tag in ("joint", "tendon"):
                data.couplings.append(f"<equality><{element.tag}> couples "
                                      f"{element.get('joint1') or element.get('tendon1')!r} and "
                                      f"{element.get('joint2') or element.get('tendon2')!r}")
    return data


_READERS = {"urdf": ("robot", _urdf), "sdf": ("sdf", _sdf), "mjcf": ("mujoco", _mjcf)}


def read_file_data(text: str, fmt: str, where: str) -> JointFileData:
    """Read :class:`JointFileData` from a model's text (``fmt``: ``urdf``, ``sdf`` or ``mjcf``).

    Raises:
        ValueError: the text is not well-formed XML of that format, or a value is not a number.
    """
    tag, reader = _READERS[fmt]
    root = xml_root(text, f"{fmt.upper()} ({where})")
    if root.tag != tag:
        raise ValueError(f"malformed {fmt.upper()} ({where}): root element is <{root.tag}>, "
                         f"not <{tag}>")
    data = reader(root, where)
    included = [e.findtext("uri") or e.get("file") for e in root.iter("include")]
    if included:
        data.notes.append(f"{where}: the Coulomb friction in the included {included} is not "
                          "read (Drake ignores it too): pass coulomb= for their joints")
    return data
