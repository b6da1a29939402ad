"""Turning a parsed model into the plant the planner needs: base welded, an actuator on every
joint, the caller's overrides set before ``Finalize``.

``build_plant`` is the one place this happens, for the planning plant and for every plant built
later (:meth:`Robot.make_plant`), so all of them are the same model.
"""

import dataclasses
import math
import re

__all__ = ["BuildOptions", "BuildInfo", "build_plant", "actuators_by_joint", "moving_joints",
           "ordered_joints", "choose_joints", "default_position", "lock_joints", "FLOATING"]

#: ``base=FLOATING`` asks for a floating base (refused: the method needs a fixed base).
FLOATING = "floating"


@dataclasses.dataclass(frozen=True)
class BuildOptions:
    """How to assemble the plant; the per-joint overrides are keyed by joint name.

    Attributes:
        base: ``X_WB``, pose of the free root body in the world (a ``RigidTransform``), or None
            for the identity.
        torque_limits: ``{joint: (lower, upper)}``, N m (N for prismatic joints), link side.
        velocity_limits: ``{joint: v_max}``, rad/s (m/s).
        viscous: ``{joint: Dv}``, N m s/rad, link side (set as Drake joint damping).
        coulomb: ``{joint: Fc}``, N m, link side (carried by the robot, not by Drake).
        gear_ratio: ``{joint: r}``, motor angle per link angle (on the Drake actuator).
        rotor_inertia: ``{joint: J_m}``, kg m^2, motor side (on the Drake actuator; Drake reflects
            ``J_m r^2`` into M).
        joints: the joints to plan, by name (None: the default choice, see
            :func:`choose_joints`); every other single-dof joint is locked.
        locked_joints: ``{joint: position}``, rad (m for prismatic joints), for joints to lock
            (None as the value: the default position).
        tool_frame: the tool frame's name, if given (the default chain ends at its body).
    """

    base: object = None
    torque_limits: dict = dataclasses.field(default_factory=dict)
    velocity_limits: dict = dataclasses.field(default_factory=dict)
    viscous: dict = dataclasses.field(default_factory=dict)
    coulomb: dict = dataclasses.field(default_factory=dict)
    gear_ratio: dict = dataclasses.field(default_factory=dict)
    rotor_inertia: dict = dataclasses.field(default_factory=dict)
    joints: tuple | None = None
    locked_joints: dict = dataclasses.field(default_factory=dict)
    tool_frame: str | None = None


@dataclasses.dataclass
class BuildInfo:
    """What ``build_plant`` did.

    Attributes:
        instances: the model instances of the robot.
        effort: ``{joint: (lower, upper)}`` torque limits found (override, file or actuator);
            joints with none are missing.
        coulomb: ``{joint: Fc}``, N m (override, else file, else 0).
        couplings: descriptions of coupled joints the file declares.
        dropped: notes on collision geometry dropped (SceneGraph plants only).
        welded: name of the body welded to the world, or None.
        added_actuators: joints that had no actuator in the model and got one.
        notes: other remarks on the model (e.g. parts whose file data is not read).
        locked: ``{joint: position}`` of the joints welded at a position (rad or m).
        parser_messages: Drake's parser warnings, one line per kind.
    """

    instances: list
    effort: dict
    coulomb: dict
    couplings: list
    dropped: list
    welded: str | None
    added_actuators: list = dataclasses.field(default_factory=list)
    notes: list = dataclasses.field(default_factory=list)
    locked: dict = dataclasses.field(default_factory=dict)
    parser_messages: list = dataclasses.field(default_factory=list)


#: Joint names that look like an end effector's (locked by default when they end a chain).
_GRIPPER = re.compile(r"grip|finger|jaw|claw|hand|thumb", re.IGNORECASE)


def _parent_joint(plant, joints, body):
    return next((j for j in joints if j.child_body().index() == body.index()), None)


def _chain_to(plant, all_joints, body):
    """The joints (moving or not) from the world to ``body``, base first."""
    chain = []
    while body.index() != plant.world_body().index():
        joint = _parent_joint(plant, all_joints, body)
        if joint is None:
            break
        chain.append(joint)
        body = joint.parent_body()
    return chain[::-1]


def default_position(joint) -> float:
    """The position a joint is locked at by default: 0, or the middle of its range when 0 is
    outside it (the finite end when the other is infinite)."""
    lower, upper = float(joint.position_lower_limits()[0]), float(joint.position_upper_limits()[0])
    if lower <= 0.0 <= upper:
        return 0.0
    if math.isfinite(lower) and math.isfinite(upper):
        return 0.5 * (lower + upper)
    return lower if math.isfinite(lower) else upper


def choose_joints(plant, instances, options: BuildOptions, mimics: list, description: str):
    """Which single-dof joints to plan and which to lock, and why.

    With ``options.joints`` those are planned (all must exist and move) and every other moving
    joint is locked. Else: joints named like an end effector's (grip, finger, jaw, claw, hand,
    thumb) with an arm joint before them and no planned joint after them, and the mimic followers of locked joints, are
    locked; then the joints off the chain from the world to the tool frame's body (the frame
    ``options.tool_frame`` names, else ``tool0`` if the model has one); the joints left must form one chain (else the user is asked to choose). ``options.locked_joints`` are
    locked in any case.

    Returns:
        ``(planned, {name: reason})``: the planned joints, and the joints to lock with the reason.

    Raises:
        ValueError: unknown joint names, a joint both planned and locked, planned joints that
            branch (naming the branches and ``joints=``).
    """
    all_joints = [plant.get_joint(i) for mi in instances for i in plant.GetJointIndices(mi)]
    moving = [j for j in all_joints if j.num_velocities() == 1 and j.num_positions() == 1]
    names = [j.name() for j in moving]
    locked_given = dict(options.locked_joints or {})
    unknown = [n for n in locked_given if n not in names]
    if unknown:
        raise ValueError(f"{description}: locked_joints names {unknown}, which are not moving "
                         f"joints of the model; the joints are {names}")
    reasons = {}
    if options.joints is not None:
        wanted = list(options.joints)
        unknown = [n for n in wanted if n not in names]
        if unknown:
            raise ValueError(f"{description}: joints names {unknown}, which are not moving joints "
                             f"of the model; the joints are {names}")
        both = [n for n in wanted if n in locked_given]
        if both:
            raise ValueError(f"{description}: joints {both} are given in joints= and in "
                             "locked_joints=; a joint is planned or locked, not both")
        for name in names:
            if name not in wanted:
                reasons[name] = ("locked_joints=" if name in locked_given
                                 else "not in joints=")
    else:
        for name in locked_given:
            reasons[name] = "locked_joints="
        children = {}
        for j in moving:
            children.setdefault(j.parent_body().index(), []).append(j)

        def downstream(joint):
            out, todo = [], [joint.child_body()]
            while todo:
                body = todo.pop()
                for other in all_joints:
                    if other.parent_body().index() == body.index():
                        if other in moving:
                            out.append(other)
                        todo.append(other.child_body())
            return out

        def arm_before(joint):
            """An arm joint (not named like an end effector's) moves this one's parent."""
            return any(c in moving and not _GRIPPER.search(c.name())
                       for c in _chain_to(plant, all_joints, joint.parent_body()))

        followers = {f: leader for f, leader, *_ in mimics}
        changed = True
        while changed:
            changed = False
            for j in moving:
                name = j.name()
                if name in reasons:
                    continue
                if followers.get(name) in reasons:
                    reasons[name] = f"mimic of locked joint {followers[name]!r}"
                    changed = True
                elif _GRIPPER.search(name) and arm_before(j) and all(o.name() in reasons or
                                                   followers.get(o.name()) == name
                                                   or _GRIPPER.search(o.name())
                                                   for o in downstream(j)):
                    reasons[name] = "an end effector's joint at the end of the chain"
                    changed = True
        tool = options.tool_frame or "tool0"
        frames = [plant.GetFrameByName(tool, mi) for mi in instances
                  if plant.HasFrameNamed(tool, mi)]
        if len(frames) == 1:
            chain = {j.name() for j in _chain_to(plant, all_joints, frames[0].body())}
            for name in names:
                if name not in chain and name not in reasons:
                    reasons[name] = f"not on the chain to the tool frame {tool!r}"
    planned = sorted((j for j in moving if j.name() not in reasons),
                     key=lambda j: len(_chain_to(plant, all_joints, j.child_body())))
    if not planned or options.joints is not None:
        return planned, reasons  # joints= chosen by the user may branch (two fingers, say)
    # The default choice must be one chain: each one's chain to the world holds the others
    # before it.
    tips = [j for j in planned
            if not any(j.name() in {c.name() for c in _chain_to(plant, all_joints,
                                                                o.child_body())[:-1]}
                       for o in planned if o is not j)]
    if len(tips) > 1:
        branches = [[c.name() for c in _chain_to(plant, all_joints, tip.child_body())
                     if c in planned] for tip in tips]
        raise ValueError(f"{description}: the planned joints branch into {len(tips)} chains "
                         f"{branches}: choose one with joints=[...] (the others are locked, "
                         "locked_joints={name: position} sets where) or tool_frame=")
    return planned, reasons


def _lock(plant, joint, value: float, description: str) -> None:
    """Replace ``joint`` by a weld at ``value`` (rad or m), its actuators removed."""
    from pydrake.common.eigen_geometry import AngleAxis
    from pydrake.math import RigidTransform

    kind = joint.type_name()
    if kind in ("revolute", "continuous"):
        X_FM = RigidTransform(AngleAxis(value, joint.revolute_axis()), [0.0, 0.0, 0.0])
    elif kind == "prismatic":
        X_FM = RigidTransform(value * joint.translation_axis())
    else:
        raise ValueError(f"{description}: joint {joint.name()!r} is a {kind} joint, which cannot "
                         "be locked; plan it (joints=) or make it fixed in the model")
    lower, upper = float(joint.position_lower_limits()[0]), float(joint.position_upper_limits()[0])
    if not lower - 1e-12 <= value <= upper + 1e-12:
        raise ValueError(f"{description}: locked_joints[{joint.name()!r}] = {value} is outside "
                         f"the joint's range [{lower}, {upper}]")
    for index in list(plant.GetJointActuatorIndices()):
        if plant.get_joint_actuator(index).joint().index() == joint.index():
            plant.RemoveJointActuator(plant.get_joint_actuator(index))
    parent, child = joint.frame_on_parent(), joint.frame_on_child()
    plant.RemoveJoint(joint)
    plant.WeldFrames(parent, child, X_FM)


def lock_joints(plant, instances, options: BuildOptions, mimics: list, couplings: list,
                description: str):
    """Weld the joints :func:`choose_joints` locks; drop the mimic couplings that involve a
    locked joint (their coupler constraints too, when no other remains).

    Returns:
        ``(locked, couplings, notes)``: ``{joint: position}``, the couplings left (to refuse),
        and notes for ``robot.notes``.
    """
    planned, reasons = choose_joints(plant, instances, options, mimics, description)
    if not reasons:
        return {}, couplings, []
    given = dict(options.locked_joints or {})
    joints = {plant.get_joint(i).name(): plant.get_joint(i)
              for mi in instances for i in plant.GetJointIndices(mi)}
    locked = {}
    for name in reasons:
        value = given.get(name)
        locked[name] = float(default_position(joints[name]) if value is None else value)
    # A mimic follower locked with its leader sits where the coupling puts it.
    for follower, leader, multiplier, offset in mimics:
        if follower in locked and leader in locked and given.get(follower) is None:
            locked[follower] = float(multiplier * locked[leader] + offset)
    dropped = [(f, leader) for f, leader, *_ in mimics if f in locked or leader in locked]
    kept = [c for c in couplings
            if not any(f"joint {f!r} mimics joint {leader!r}" in c for f, leader in dropped)]
    if dropped and plant.num_constraints():
        if len(kept) != len(couplings) - len(dropped) or len(dropped) != plant.num_constraints():
            raise ValueError(f"{description}: the model couples joints {dropped} of which some "
                             f"are locked, and has {plant.num_constraints()} constraints: "
                             "cannot tell which to drop; remove the couplings from the model")
        for constraint in list(plant.GetConstraintIds()):
            plant.RemoveConstraint(constraint)
    if plant.num_constraints():
        raise ValueError(f"{description}: cannot lock the joints {sorted(locked)}: the plant has "
                         f"{plant.num_constraints()} constraints (couplers, e.g. from <mimic>) "
                         "that cannot be traced to the model file's joints (models added by "
                         "add_model=); load the file with Robot.from_file, or remove the coupling")
    unit = {name: ("m" if joints[name].type_name() == "prismatic" else "rad") for name in locked}
    planned_names = [j.name() for j in planned]
    for name, value in locked.items():
        _lock(plant, joints[name], value, description)  # the joint object is gone after this
    notes = [f"joint {name!r} locked at {locked[name]:g} {unit[name]} ({reasons[name]})"
             for name in locked]
    if options.joints is None:
        notes.append(f"planned joints {planned_names}; pass joints=[...] to plan "
                     "others (locked_joints={name: position} sets where the rest are locked)")
    notes.extend(f"mimic coupling dropped: joint {f!r} follows {leader!r}, which is locked"
                 if leader in locked else f"mimic coupling dropped: joint {f!r} (locked) follows "
                 f"{leader!r}" for f, leader in dropped)
    return locked, kept, notes


def _free_root_bodies(plant, instances):
    children = {plant.get_joint(j).child_body().index() for j in plant.GetJointIndices()}
    world = plant.world_body().index()
    return [plant.get_body(b) for mi in instances for b in plant.GetBodyIndices(mi)
            if b not in children and b != world]


def _weld_base(plant, instances, base, description) -> str | None:
    from pydrake.math import RigidTransform

    if isinstance(base, str):
        if base == FLOATING:
            raise ValueError(f"{description}: base='floating' is not supported: time-optimal "
                             "planning along a path needs a fixed-base manipulator. Leave base "
                             "unset to weld the root link to the world, or give its pose as a "
                             "RigidTransform")
        raise ValueError(f"{description}: base must be None, a RigidTransform X_WB or 'floating', "
                         f"got {base!r}")
    if base is not None and not isinstance(base, RigidTransform):
        raise ValueError(f"{description}: base must be a pydrake RigidTransform (pose of the root "
                         f"link in the world), got {type(base).__name__}")
    free = _free_root_bodies(plant, instances)
    if len(free) > 1:
        raise ValueError(f"{description}: {len(free)} bodies have no joint to a parent "
                         f"({[b.name() for b in free]}); a single fixed-base arm is expected. "
                         "Connect them with joints in the model, or weld them in a model-"
                         "directives file (add_weld)")
    if not free:
        if base is None:
            return None
        # The model welds itself to the world (URDF 'world' link, add_weld): base= replaces
        # that weld, so the root link sits at X_WB.
        welds = [plant.get_joint(j) for mi in instances for j in plant.GetJointIndices(mi)
                 if plant.get_joint(j).parent_body().index() == plant.world_body().index()
                 and plant.get_joint(j).num_velocities() == 0]
        if len(welds) != 1:
            raise ValueError(f"{description}: base= was given, but the model is fixed to the "
                             f"world by {len(welds)} welds; base= needs one free root link or "
                             "one weld to replace")
        body = welds[0].child_body()
        plant.RemoveJoint(welds[0])
        plant.WeldFrames(plant.world_frame(), body.body_frame(), base)
        return body.name()
    body = free[0]
    plant.WeldFrames(plant.world_frame(), body.body_frame(),
                     RigidTransform() if base is None else base)
    return body.name()


def actuators_by_joint(plant) -> dict:
    """``{JointIndex: JointActuator}`` of the plant (finalized or not)."""
    actuators = (plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices())
    return {actuator.joint().index(): actuator for actuator in actuators}


def moving_joints(plant, instances, description):
    """The joints of ``instances`` that move, in the order of ``GetJointIndices``.

    Raises:
        ValueError: a joint with more than one degree of freedom (named, with its type).
    """
    joints = []
    for mi in instances:
        for index in plant.GetJointIndices(mi):
            joint = plant.get_joint(index)
            if joint.num_velocities() == 0:
                continue
            if joint.num_velocities() != 1 or joint.num_positions() != 1:
                raise ValueError(f"{description}: joint {joint.name()!r} is a "
                                 f"{joint.type_name()} joint with {joint.num_velocities()} "
                                 "degrees of freedom; only single-dof joints (revolute, "
                                 "prismatic) are supported. A floating joint to the root link "
                                 "is not needed: the root is welded to the world by default")
            joints.append(joint)
    return joints


def ordered_joints(plant, instances, description):
    """The moving joints of ``instances`` of the finalized ``plant`` in velocity order; every
    degree of freedom of the plant must belong to one of them.

    Raises:
        ValueError: multi-dof joints, degrees of freedom outside ``instances``, no moving joint,
            or joint names used twice.
    """
    joints = sorted(moving_joints(plant, instances, description), key=lambda j: j.velocity_start())
    n = plant.num_velocities()
    if plant.num_positions() != n or [j.velocity_start() for j in joints] != list(range(n)):
        mine = {j.index() for j in joints}
        others = [f"{plant.get_joint(i).name()} ({plant.get_joint(i).type_name()})"
                  for i in plant.GetJointIndices()
                  if plant.get_joint(i).num_velocities() > 0 and i not in mine]
        raise ValueError(f"{description}: the plant has degrees of freedom outside the robot: "
                         f"{others}; the planner moves every degree of freedom of the plant, so "
                         "weld or remove the other models")
    if not joints:
        raise ValueError(f"{description}: the model has no moving joints")
    names = [j.name() for j in joints]
    duplicates = sorted({x for x in names if names.count(x) > 1})
    if duplicates:
        raise ValueError(f"{description}: joint names {duplicates} occur in more than one model "
                         "instance; joint names must be unique across the robot")
    return joints


def build_plant(source, options: BuildOptions, plant, *, file_data: dict, scene_graph=False):
    """Parse ``source`` into the unfinalized ``plant`` and prepare it for planning.

    Args:
        source: a :class:`~drake_topt.robot._source.ModelSource`.
        options: :class:`BuildOptions` (overrides by joint name).
        file_data: ``source.file_data()`` (passed in so a file is read once).
        scene_graph: the plant is registered with a SceneGraph.

    Returns:
        :class:`BuildInfo`. The plant is left unfinalized.

    Raises:
        ValueError: parse failure, more than one free root body, multi-dof joints, a
            'floating' base.
    """
    description = source.description
    if isinstance(options.base, str):  # refuse 'floating' before parsing
        _weld_base(plant, [], options.base, description)
    from drake_topt.robot._source import ParserMessages

    messages = ParserMessages()
    instances, dropped = source.add_to(plant, scene_graph=scene_graph, messages=messages)
    welded = _weld_base(plant, instances, options.base, description)
    couplings, mimics, notes = [], [], []
    for data in file_data.values():
        couplings.extend(data.couplings)
        mimics.extend(data.mimics)
        notes.extend(data.notes)
    locked, couplings, lock_notes = lock_joints(plant, instances, options, mimics, couplings,
                                                description)
    notes.extend(lock_notes)
    joints = moving_joints(plant, instances, description)
    actuators = actuators_by_joint(plant)

    effort, coulomb, added = {}, {}, []
    reduced = []
    for joint in joints:
        name = joint.name()
        data = (file_data.get(plant.GetModelInstanceName(joint.model_instance()))
                or file_data.get(""))
        band = options.torque_limits.get(name)
        if band is None and data is not None and max(map(abs, data.effort.get(name, (0, 0)))) > 0:
            band = data.effort[name]
        actuator = actuators.get(joint.index())
        if band is None and actuator is not None:
            limit = actuator.effort_limit()
            if math.isfinite(limit) and limit > 0:
                band = (-limit, limit)
        if band is not None:
            effort[name] = band
        if actuator is not None and band is not None:
            # Keep the plant's limit equal to the robot's (Drake's Toppra, saturations read it).
            actuator.set_effort_limit(max(abs(band[0]), abs(band[1])))
        if actuator is None:
            actuator_name = f"{name}_actuator"
            while plant.HasJointActuatorNamed(actuator_name, joint.model_instance()):
                actuator_name += "_"
            limit = max(abs(band[0]), abs(band[1])) if band is not None else math.inf
            actuator = plant.AddJointActuator(actuator_name, joint, limit)
            added.append(name)
        gear = options.gear_ratio.get(name, data.gear_ratio.get(name) if data else None)
        if gear is None and data is not None and name in data.reductions:
            gear = data.reductions[name]
            if gear != 1.0:
                reduced.append(f"{name}: {gear:g}")
        if gear is not None:
            actuator.set_default_gear_ratio(gear)
        rotor = options.rotor_inertia.get(name, data.rotor_inertia.get(name) if data else None)
        if rotor is not None:
            actuator.set_default_rotor_inertia(rotor)
        if name in options.viscous:
            joint.set_default_damping_vector([options.viscous[name]])
        if name in options.velocity_limits:
            v = options.velocity_limits[name]
            joint.set_velocity_limits([-v], [v])
        coulomb[name] = options.coulomb.get(name, data.coulomb.get(name, 0.0) if data else 0.0)
    if reduced:
        notes.append(f"gear ratios read from <mechanicalReduction> (Drake ignores it): "
                     f"{', '.join(reduced)}")
    return BuildInfo(instances=instances, effort=effort, coulomb=coulomb, couplings=couplings,
                     dropped=dropped, welded=welded, added_actuators=added, notes=notes,
                     locked=locked, parser_messages=messages.kinds())
