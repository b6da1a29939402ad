"""Turning a parsed model into the plant the planner needs: base welded, an actuator on every
joint, the caller's overrides set before ``Finalize``.

``build_plant`` is the one place this happens, for the planning plant and for every plant built
later (:meth:`Robot.make_plant`), so all of them are the same model.
"""

import dataclasses
import math

__all__ = ["BuildOptions", "BuildInfo", "build_plant", "actuators_by_joint", "moving_joints",
           "ordered_joints", "FLOATING"]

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
    """

    base: object = None
    torque_limits: dict = dataclasses.field(default_factory=dict)
    velocity_limits: dict = dataclasses.field(default_factory=dict)
    viscous: dict = dataclasses.field(default_factory=dict)
    coulomb: dict = dataclasses.field(default_factory=dict)
    gear_ratio: dict = dataclasses.field(default_factory=dict)
    rotor_inertia: dict = dataclasses.field(default_factory=dict)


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
    """

    instances: list
    effort: dict
    coulomb: dict
    couplings: list
    dropped: list
    welded: str | None
    added_actuators: list = dataclasses.field(default_factory=list)
    notes: list = dataclasses.field(default_factory=list)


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
    instances, dropped = source.add_to(plant, scene_graph=scene_graph)
    welded = _weld_base(plant, instances, options.base, description)
    joints = moving_joints(plant, instances, description)
    actuators = actuators_by_joint(plant)

    effort, coulomb, couplings, added, notes = {}, {}, [], [], []
    for data in file_data.values():
        couplings.extend(data.couplings)
        notes.extend(data.notes)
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
    return BuildInfo(instances=instances, effort=effort, coulomb=coulomb, couplings=couplings,
                     dropped=dropped, welded=welded, added_actuators=added, notes=notes)
