"""Robot models: a finalized Drake ``MultibodyPlant`` plus the per-joint data the planner needs.

The complete model (1) of the paper:

    M(q) q'' + C(q, q') q' + g(q) + Dv q' + Fc sgn(q') = tau                     (1)

All torques, friction coefficients and limits are **link side** (after the gearbox), in N m,
N m s/rad and rad, rad/s (N, N s/m, m, m/s for prismatic joints). ``M`` includes the reflected
rotor inertia ``J_m r^2`` of each actuator (Drake's ``CalcMassMatrix`` adds it).

Three routes in: a model file (:meth:`Robot.from_file`: URDF, SDFormat, MJCF, xacro, model
directives), a plant you built (:meth:`Robot.from_plant`), and the bundled models
(:meth:`Robot.bundled`). Every constructor takes the same keyword overrides for what published
files often lack or get wrong (see :meth:`Robot.from_file`).
"""

import dataclasses
import logging
import math
from pathlib import Path

import numpy as np

from drake_topt.robot._assembly import (FLOATING, BuildInfo, BuildOptions, actuators_by_joint,
                                         build_plant, ordered_joints)
from drake_topt.robot._bundled import bundled_model_path
from drake_topt.robot._packages import collect_packages
from drake_topt.robot._source import ModelSource, model_format

__all__ = ["Robot", "FLOATING"]

_log = logging.getLogger("drake_topt.robot")

#: The per-joint keyword overrides every constructor takes.
OVERRIDES = ("torque_limits", "velocity_limits", "viscous", "coulomb", "gear_ratio",
             "rotor_inertia")

# override -> (what it must be, unit)
_OVERRIDE_RULES = {
    "torque_limits": ("positive", "N m, link side"),
    "velocity_limits": ("positive", "rad/s"),
    "viscous": ("nonnegative", "N m s/rad, link side"),
    "coulomb": ("nonnegative", "N m, link side"),
    "gear_ratio": ("positive", "motor angle per link angle"),
    "rotor_inertia": ("nonnegative", "kg m^2, motor side"),
}


def _looks_like_xml(text: str) -> bool:
    return text.lstrip().startswith("<")


def _per_joint(value, what: str, names: tuple) -> dict:
    """An override as ``{joint name: float}``: from None, a scalar, a sequence in joint order, or
    a dict by joint name."""
    if value is None:
        return {}
    rule, unit = _OVERRIDE_RULES[what]
    if isinstance(value, dict):
        unknown = [k for k in value if k not in names]
        if unknown:
            raise ValueError(f"{what}: unknown joints {unknown}; the joints are {list(names)}")
        items = list(value.items())
    else:
        from drake_topt.validation import real_array

        arr = real_array(value, what)
        if arr.ndim == 0:
            arr = np.full(len(names), float(arr))
        if arr.shape != (len(names),):
            raise ValueError(f"{what} must have one entry per joint {list(names)} ({len(names)}), "
                             f"or be a dict by joint name; got shape {arr.shape}")
        items = list(zip(names, arr))
    out = {}
    for name, v in items:
        if isinstance(v, (bool, np.bool_)):
            raise ValueError(f"{what}[{name!r}] must be a number ({unit}), got {v!r}")
        try:
            v = float(v)
        except (TypeError, ValueError):
            raise ValueError(f"{what}[{name!r}] must be a number ({unit}), got {v!r}") from None
        ok = math.isfinite(v) and (v > 0 if rule == "positive" else v >= 0)
        if not ok:
            raise ValueError(f"{what}[{name!r}] must be finite and "
                             f"{'> 0' if rule == 'positive' else '>= 0'} ({unit}), got {v}")
        out[name] = v
    return out


def _joint_choice(joints, locked_joints):
    """``joints=`` and ``locked_joints=`` checked: a tuple of names (or None), a dict name ->
    float or None (the default position)."""
    if joints is not None:
        if isinstance(joints, str) or not all(isinstance(n, str) for n in joints):
            raise ValueError(f"joints must be a list of joint names, got {joints!r}")
        joints = tuple(joints)
        if len(set(joints)) != len(joints):
            raise ValueError(f"joints names a joint twice: {list(joints)}")
        if not joints:
            raise ValueError("joints must name at least one joint")
    if locked_joints is None:
        return joints, {}
    if isinstance(locked_joints, (list, tuple, set)) and all(isinstance(n, str)
                                                             for n in locked_joints):
        locked_joints = dict.fromkeys(locked_joints)
    if not isinstance(locked_joints, dict):
        raise ValueError(f"locked_joints must be a dict {{joint name: position (rad or m)}}, got "
                         f"{locked_joints!r}")
    out = {}
    for key, value in locked_joints.items():
        if not isinstance(key, str):
            raise ValueError(f"locked_joints keys must be joint names, got {key!r}")
        if value is not None:
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) \
                    or not math.isfinite(float(value)):
                raise ValueError(f"locked_joints[{key!r}] must be a finite position (rad or m) "
                                 f"or None (the default), got {value!r}")
            value = float(value)
        out[key] = value
    return joints, out


def _massless_links(plant, instances) -> tuple[list[str], bool]:
    """The moving links whose welded group has no mass, and whether no moving link has mass."""
    welded_to_world = {b.index() for b in plant.GetBodiesWeldedTo(plant.world_body())}
    moving = [i for mi in instances for i in plant.GetBodyIndices(mi) if i not in welded_to_world]
    seen, massless = set(), []
    for index in moving:
        if index in seen:
            continue
        group = plant.GetBodiesWeldedTo(plant.get_body(index))
        seen.update(b.index() for b in group)
        if sum(b.default_mass() for b in group) <= 0:
            massless.extend(b.name() for b in group)
    return massless, bool(moving) and all(plant.get_body(i).default_mass() <= 0 for i in moving)


@dataclasses.dataclass(frozen=True, eq=False)
class Robot:
    """A manipulator with the complete dynamic model (1).

    Build one with :meth:`from_file`, :meth:`from_plant`, :meth:`from_urdf`, :meth:`bundled` or
    :func:`~drake_topt.robot.load_robot`. Arrays have shape ``(n,)`` in the plant's velocity order
    (the order of :attr:`joint_names`).

    Attributes:
        name: model name.
        plant: finalized continuous-time ``MultibodyPlant`` (link side, reflected rotor inertia
            included in ``M``, joint damping = ``viscous``), with no SceneGraph. Use
            :meth:`make_plant` for a fresh plant in a diagram.
        joint_names: names of the actuated joints, in velocity order.
        viscous: ``Dv``, viscous friction, N m s/rad, link side (Drake joint damping).
        coulomb: ``Fc``, Coulomb friction, N m, link side (read from the file: URDF
            ``<dynamics friction>``, SDFormat ``<friction>``, MJCF ``frictionloss``).
        torque_lower, torque_upper: torque limits, N m, link side.
        velocity_lower, velocity_upper: joint speed limits, rad/s (inf where the file has none).
        position_lower, position_upper: joint position limits, rad.
        gear_ratio: ``r``, motor angle per link angle (theta = r q); ones where the file has none.
        rotor_inertia: ``J_m``, kg m^2, motor side; zeros where the file has none.
        tool_frame: name of the frame used for Cartesian quantities (``tool0`` if present, else
            the body frame of the last joint's child link).
        urdf_text: the URDF text for robots parsed from URDF text or xacro, else ``""``.
        source: where the model came from (for messages).
        massless: True when no moving link has mass (only possible with ``allow_massless=True``):
            torque limits are then meaningless, and the planner plans with velocity and
            acceleration limits only.
        massless_links: the moving links without mass (welded groups), ``()`` normally.
        locked_joints: ``{joint: position}`` (rad, m for prismatic joints) of the model's joints
            that are welded at a position (not planned); ``{}`` when none.
        notes: what loading changed or read on the way (base welded, joints locked, actuators
            added, gear ratios read, geometry dropped, Drake's parser warnings once per kind).
    """

    name: str
    plant: object
    joint_names: tuple
    viscous: np.ndarray
    coulomb: np.ndarray
    torque_lower: np.ndarray
    torque_upper: np.ndarray
    velocity_lower: np.ndarray
    velocity_upper: np.ndarray
    position_lower: np.ndarray
    position_upper: np.ndarray
    gear_ratio: np.ndarray
    rotor_inertia: np.ndarray
    tool_frame: str
    urdf_text: str = ""
    source: str = ""
    massless: bool = False
    massless_links: tuple = ()
    locked_joints: dict = dataclasses.field(default_factory=dict)
    notes: tuple = ()
    _model: object = dataclasses.field(default=None, repr=False)
    _options: object = dataclasses.field(default=None, repr=False)
    _file_data: object = dataclasses.field(default=None, repr=False)

    # ------------------------------------------------------------------ construction
    @classmethod
    def bundled(cls, name: str = "m16ib", **kwargs) -> "Robot":
        """One of the bundled models (``"m16ib"``, ``"puma560"``); keywords as :meth:`from_file`."""
        return cls.from_file(bundled_model_path(name), **kwargs)

    @classmethod
    def from_urdf(cls, path_or_text, **kwargs) -> "Robot":
        """A URDF given as a file path (parsed as :meth:`from_file`) or as the XML text itself.

        Text has no folder: relative mesh paths in it cannot resolve (``package://`` URIs can,
        through ``package_map``). Keywords as :meth:`from_file`.
        """
        if isinstance(path_or_text, Path) or (isinstance(path_or_text, str)
                                              and not _looks_like_xml(path_or_text)):
            return cls.from_file(path_or_text, **kwargs)
        if not isinstance(path_or_text, str):
            raise ValueError(f"path_or_text must be a path or URDF text, got "
                             f"{type(path_or_text).__name__}")
        package_map = kwargs.pop("package_map", None)
        packages = collect_packages(package_map, model_file=None,
                                    ros_package_path=kwargs.pop("ros_package_path", True))
        source = ModelSource(fmt="urdf", text=path_or_text, packages=packages,
                             description="<URDF text>")
        return cls._load(source, **kwargs)

    @classmethod
    def from_file(cls, path, *, package_map=None, xacro_args: dict | None = None,
                  search_upstream: bool = True, ros_package_path: bool = True,
                  **kwargs) -> "Robot":
        """Load a model file: URDF (``.urdf``), SDFormat (``.sdf``), MJCF (``.xml``), xacro
        (``.xacro``, ``.urdf.xacro``) or Drake model directives (``.dmd.yaml``).

        The file is parsed with its location (Drake ``Parser.AddModels``), so relative URIs
        resolve; ``package://`` URIs resolve through ``package_map``, the ``package.xml`` files
        in the model's folder and above it, and ``ROS_PACKAGE_PATH`` (in that order).

        Args:
            path: the model file.
            package_map: a Drake ``PackageMap`` or a dict ``{package name: folder}``.
            xacro_args: xacro arguments ``{name: value}`` (``name:=value``), for ``.xacro``.
            search_upstream: use ``package.xml`` files above the model.
            ros_package_path: use the ``ROS_PACKAGE_PATH`` environment variable.
            name: the robot's name (default: the model's).
            base: ``X_WB`` (``RigidTransform``), the pose in the world of the model's one free
                root link, which is welded there (default: identity). ``"floating"`` is refused.
            tool_frame: frame for Cartesian quantities (default ``tool0`` if present, else the
                last joint's child link).
            torque_limits: N m, link side; one value per joint (velocity order), a scalar, or a
                dict by joint name (for the joints given). Replaces ``<limit effort>`` (needed
                where the file has ``effort="0"`` or none).
            velocity_limits: rad/s, symmetric, same forms.
            viscous: ``Dv``, N m s/rad, link side (becomes Drake joint damping).
            coulomb: ``Fc``, N m, link side.
            gear_ratio: ``r``, motor angle per link angle (on the Drake actuator).
            rotor_inertia: ``J_m``, kg m^2, motor side (on the Drake actuator: ``J_m r^2``
                enters M).
            allow_massless: accept moving links without mass (a kinematics-only file); the
                robot then has ``massless=True`` and plans are velocity/acceleration limited.
            joints: the joints to plan, by name, in the model's order (base to tool); every
                other joint is locked. Default: every joint but an end effector's (a joint named
                grip*, finger*, jaw*, claw*, hand*, thumb* that ends an arm's chain), the mimic
                followers of locked joints, and joints off the chain to the tool frame
                (``tool_frame``, else ``tool0`` if the model has one); ``robot.notes`` says
                which joints are locked and why.
            locked_joints: ``{name: position}`` (rad, m for prismatic joints) of joints to lock
                and where; a joint locked by default sits at 0, or the middle of its range when
                0 is outside it. A locked joint is a weld in every plant of the robot.

        Raises:
            ValueError: missing or malformed file; a floating or multi-rooted model; joints with
                more than one degree of freedom; coupled joints (URDF/SDF ``<mimic>``, MJCF
                ``<equality><joint>``); massless moving links (unless ``allow_massless``);
                joints without a torque limit (naming them and ``torque_limits=``).
            ImportError: a ``.xacro`` file without the ``xacro`` package (install
                ``drake_topt[xacro]``).
        """
        path = Path(path).expanduser()
        if not path.is_file():
            raise ValueError(f"model file not found: {path}")
        path = path.resolve()
        fmt = model_format(path)
        packages = collect_packages(package_map, model_file=path, search_upstream=search_upstream,
                                    ros_package_path=ros_package_path)
        if fmt == "xacro":
            from drake_topt.robot._xacro import expand_xacro

            text = expand_xacro(path, packages=packages, mappings=xacro_args)
            source = ModelSource(fmt="urdf", path=str(path), text=text, packages=packages,
                                 description=str(path))
        else:
            if xacro_args:
                raise ValueError(f"xacro_args given, but {path} is not a .xacro file")
            source = ModelSource(fmt=fmt, path=str(path), packages=packages,
                                 description=str(path))
        return cls._load(source, **kwargs)

    @classmethod
    def from_plant(cls, plant, model_instance=None, *, add_model=None, name: str | None = None,
                   tool_frame: str | None = None, allow_massless: bool = False,
                   **overrides) -> "Robot":
        """A robot from a finalized ``MultibodyPlant`` you built (base welded by you).

        Friction and limits are read from the plant: joint damping (``viscous``), the actuators'
        effort limits (``torque_limits``), gear ratios and rotor inertias, joint velocity and
        position limits. Drake plants carry no Coulomb friction: pass ``coulomb=`` (else 0).

        Two ways, because Drake cannot copy a finalized plant:

        * without ``add_model``: the planner uses your plant as it is. ``torque_limits``,
          ``velocity_limits`` and ``coulomb`` may be overridden (they live in the robot);
          ``viscous``, ``gear_ratio`` and ``rotor_inertia`` are inside the plant's dynamics and
          cannot change after ``Finalize``, so overriding them is refused. :meth:`make_plant`
          (simulation, visualization) is not available.
        * with ``add_model``, a callable ``add_model(plant)`` that adds the same model to an
          unfinalized plant (e.g. ``lambda p: Parser(p).AddModels(file)`` plus your welds) and
          returns its model instances (or None): the robot builds its own plants with it, with
          every override, and :meth:`make_plant` works. ``plant`` is then only checked to have
          the same joints.

        Args:
            plant: a finalized ``MultibodyPlant`` (it may be connected to your SceneGraph).
            model_instance: the robot's model instance (default: the whole plant). Every other
                instance must be welded (the planner moves all degrees of freedom).
            add_model, name, tool_frame, allow_massless, overrides: see above and
                :meth:`from_file`.

        Raises:
            ValueError: the plant is not finalized, has a floating base or degrees of freedom
                outside ``model_instance``; ``model_instance`` is not one of the plant's,
                ``add_model`` not callable, ``name`` or ``tool_frame`` not a string; a refused
                override; as :meth:`from_file`.
        """
        if not hasattr(plant, "is_finalized") or not plant.is_finalized():
            raise ValueError("plant must be a finalized MultibodyPlant (call plant.Finalize())")
        if model_instance is not None:
            model_instance = _plant_model_instance(plant, model_instance)
        if add_model is not None and not callable(add_model):
            raise ValueError(f"add_model must be a callable add_model(plant) or None, got "
                             f"{add_model!r}")
        if name is not None and not isinstance(name, str):
            raise ValueError(f"name must be a string or None, got {name!r}")
        unknown = set(overrides) - set(OVERRIDES) - {"base", "joints", "locked_joints"}
        if unknown:
            raise TypeError(f"from_plant() got unexpected keyword arguments {sorted(unknown)}")
        if add_model is None and any(overrides.get(k) is not None
                                     for k in ("joints", "locked_joints")):
            raise ValueError("joints= and locked_joints= need a model to lock joints in: the "
                             "plant is finalized (weld them before Finalize), or pass add_model=")
        if add_model is None:
            overrides.pop("joints", None)
            overrides.pop("locked_joints", None)
        floating = [plant.get_body(b).name() for b in plant.GetFloatingBaseBodies()
                    if model_instance is None or plant.get_body(b).model_instance() == model_instance]
        if floating:
            raise ValueError(f"the plant has floating base bodies {floating}: weld the robot's root "
                             "link to the world before Finalize (plant.WeldFrames(plant."
                             "world_frame(), plant.GetFrameByName(root_link)))")
        instances = ([model_instance] if model_instance is not None else
                     [mi for mi in map(_model_instance_index, range(plant.num_model_instances()))
                      if plant.GetBodyIndices(mi) and int(mi) != 0])
        joints = ordered_joints(plant, instances, "the plant")
        owners = sorted({int(j.model_instance()) for j in joints})
        label = name or (plant.GetModelInstanceName(model_instance) if model_instance is not None
                         else plant.GetModelInstanceName(joints[0].model_instance())
                         if len(owners) == 1 else "plant")
        description = f"plant {label!r}"
        if add_model is not None:
            if "base" in overrides and overrides["base"] is not None:
                raise ValueError("base= cannot be used with add_model=: weld the base inside "
                                 "add_model")
            overrides.pop("base", None)
            source = ModelSource(fmt="function", add_model=add_model,
                                 description=f"add_model {getattr(add_model, '__name__', '')!s}")
            robot = cls._load(source, name=label, tool_frame=tool_frame,
                              allow_massless=allow_massless, **overrides)
            expected = tuple(j.name() for j in joints if j.name() not in robot.locked_joints)
            if robot.joint_names != expected:
                raise ValueError(f"add_model builds the joints {list(robot.joint_names)}, the "
                                 f"plant has {list(expected)}; they must be the same model")
            return robot
        if overrides.pop("base", None) is not None:
            raise ValueError("base= needs a model to weld: the plant is finalized (weld before "
                             "Finalize), or pass add_model=")
        names = tuple(j.name() for j in joints)
        resolved = {key: _per_joint(overrides.get(key), key, names) for key in OVERRIDES}
        actuators = actuators_by_joint(plant)
        current = {
            "viscous": {j.name(): float(j.default_damping_vector()[0]) for j in joints},
            "gear_ratio": {j.name(): (actuators[j.index()].default_gear_ratio()
                                      if j.index() in actuators else 1.0) for j in joints},
            "rotor_inertia": {j.name(): (actuators[j.index()].default_rotor_inertia()
                                         if j.index() in actuators else 0.0) for j in joints},
        }
        for key in ("viscous", "gear_ratio", "rotor_inertia"):
            changed = [j for j, v in resolved[key].items()
                       if not np.isclose(v, current[key][j], rtol=1e-12, atol=0.0)]
            if changed:
                raise ValueError(f"{key} for joints {changed} differs from the finalized plant's; "
                                 "it is part of the plant's dynamics and cannot change after "
                                 "Finalize: set it before Finalize, or pass add_model= so the "
                                 "robot builds its own plants")
        effort = {k: (-v, v) for k, v in resolved["torque_limits"].items()}
        for joint in joints:
            actuator = actuators.get(joint.index())
            if joint.name() not in effort and actuator is not None:
                limit = actuator.effort_limit()
                if math.isfinite(limit) and limit > 0:
                    effort[joint.name()] = (-limit, limit)
        info = BuildInfo(instances=instances, effort=effort,
                         coulomb={n: resolved["coulomb"].get(n, 0.0) for n in names},
                         couplings=([f"the plant has {plant.num_constraints()} constraints "
                                     "(couplers, welds, distances)"]
                                    if plant.num_constraints() else []),
                         dropped=[], welded=None)
        options = BuildOptions(**{k: v for k, v in resolved.items()
                                  if k in ("velocity_limits", "coulomb")})
        return cls._assemble(plant, joints, info, name=label, tool_frame=tool_frame,
                             allow_massless=allow_massless, source=None, options=options,
                             file_data=None, description=description)

    @classmethod
    def _load(cls, source: ModelSource, *, name: str | None = None, base=None,
              tool_frame: str | None = None, allow_massless: bool = False, joints=None,
              locked_joints=None, **overrides) -> "Robot":
        from pydrake.multibody.plant import MultibodyPlant

        unknown = set(overrides) - set(OVERRIDES)
        if unknown:
            raise TypeError(f"unexpected keyword arguments {sorted(unknown)}; the overrides are "
                            f"{list(OVERRIDES)}")
        joints, locked_joints = _joint_choice(joints, locked_joints)
        file_data = source.file_data()
        options = BuildOptions(base=base, joints=joints, locked_joints=locked_joints,
                               tool_frame=tool_frame if isinstance(tool_frame, str) else None)
        plant = MultibodyPlant(time_step=0.0)
        info = build_plant(source, options, plant, file_data=file_data)
        plant.Finalize()
        joint_list = ordered_joints(plant, info.instances, source.description)
        names = tuple(j.name() for j in joint_list)
        if joints is not None and names != tuple(joints):
            raise ValueError(f"{source.description}: joints= must list the joints in the model's "
                             f"order, base to tool: {list(names)}; got {list(joints)}")
        # What was chosen, explicitly: every later plant (overrides, make_plant, a pickle) locks
        # the same joints at the same positions.
        options = dataclasses.replace(options, joints=names, locked_joints=dict(info.locked))
        resolved = {key: _per_joint(overrides.get(key), key, names) for key in OVERRIDES}
        if any(resolved.values()):
            resolved["torque_limits"] = {k: (-v, v) for k, v in resolved["torque_limits"].items()}
            options = dataclasses.replace(options, **resolved)
            first = info
            plant = MultibodyPlant(time_step=0.0)
            info = build_plant(source, options, plant, file_data=file_data)
            plant.Finalize()
            info.notes, info.parser_messages = first.notes, first.parser_messages
            joint_list = ordered_joints(plant, info.instances, source.description)
        for message in info.parser_messages:
            _log.info("%s: %s", source.description, message)
        label = name or plant.GetModelInstanceName(info.instances[0])
        return cls._assemble(plant, joint_list, info, name=label, tool_frame=tool_frame,
                             allow_massless=allow_massless, source=source, options=options,
                             file_data=file_data, description=source.description)

    @classmethod
    def _assemble(cls, plant, joints, info: BuildInfo, *, name, tool_frame, allow_massless,
                  source, options, file_data, description) -> "Robot":
        names = tuple(j.name() for j in joints)
        couplings = list(info.couplings)
        if plant.num_constraints() and not couplings:
            couplings.append(f"the plant has {plant.num_constraints()} constraints (e.g. coupler "
                             "constraints from <mimic>)")
        if couplings:
            raise ValueError(f"robot {name!r} ({description}): coupled joints are not supported: "
                             f"{'; '.join(couplings)}. The planner would move them as "
                             "independent joints. Plan one of them only (joints=[...], or "
                             "locked_joints={name: position} for the other), or remove the "
                             "coupling from the model")
        massless, all_massless = _massless_links(plant, info.instances)
        if massless and not allow_massless:
            raise ValueError(f"robot {name!r} ({description}): the moving links {massless} have no "
                             "mass (no <inertial>?): a torque-limited plan is meaningless. Add "
                             "the inertials, or pass allow_massless=True to plan with velocity "
                             "and acceleration limits only")
        missing = [n for n in names if n not in info.effort]
        kinematic = bool(all_massless and massless)
        if missing and kinematic:
            # A kinematics-only model: no torque limits needed (none are planned).
            info.effort.update({n: (-math.inf, math.inf) for n in missing})
            info.notes.append(f"no torque limits for the joints {missing} (a kinematics-only "
                              "model: plans are velocity and acceleration limited)")
            missing = []
        if missing:
            full = "{" + ", ".join(f"{n!r}: {info.effort[n][1]:g}" if n in info.effort
                                   else f"{n!r}: ..." for n in names) + "}"
            given = sorted(options.torque_limits) if options is not None else []
            if given:
                raise ValueError(f"robot {name!r} ({description}): torque_limits= gives the "
                                 f"joints {given}; the joints {missing} still have no torque "
                                 "limit (effort missing or 0 in the file): give every joint, "
                                 f"e.g. torque_limits={full} (N m, link side)")
            raise ValueError(f"robot {name!r} ({description}): no torque limit for the joints "
                             f"{missing} (effort missing or 0 in the file, e.g. URDF "
                             "<limit effort=\"0\">); pass torque_limits= (N m, link side: one "
                             f"per joint {list(names)}, or a dict by joint name, e.g. "
                             f"torque_limits={full})")
        actuators = actuators_by_joint(plant)
        lower = np.array([info.effort[n][0] for n in names], dtype=float)
        upper = np.array([info.effort[n][1] for n in names], dtype=float)
        if np.any(lower >= 0) or np.any(upper <= 0):
            bad = [n for n, lo, hi in zip(names, lower, upper) if not lo < 0 < hi]
            raise ValueError(f"robot {name!r}: the torque band of joints {bad} does not contain 0")
        gear = np.array([actuators[j.index()].default_gear_ratio() if j.index() in actuators
                         else 1.0 for j in joints])
        rotor = np.array([actuators[j.index()].default_rotor_inertia() if j.index() in actuators
                          else 0.0 for j in joints])
        frame = tool_frame
        if frame is not None and not isinstance(frame, str):
            raise ValueError(f"tool_frame must be a frame name (a string) or None, got {frame!r}")
        if frame is None:
            # tool0, or one prefixed tool0 (xacro prefix "left_"), else the last link.
            tools = sorted({plant.get_frame(i).name() for mi in info.instances
                            for i in plant.GetFrameIndices(mi)
                            if plant.get_frame(i).name().endswith("tool0")})
            frame = ("tool0" if "tool0" in tools else tools[0] if len(tools) == 1
                     else joints[-1].child_body().body_frame().name())
        elif not plant.HasFrameNamed(frame):
            raise ValueError(f"robot {name!r} has no frame named {frame!r}")

        def vec(f):
            return np.array([float(f(j)[0]) for j in joints])

        velocity_lower = vec(lambda j: j.velocity_lower_limits())
        velocity_upper = vec(lambda j: j.velocity_upper_limits())
        for i, n in enumerate(names):
            if n in options.velocity_limits:
                velocity_lower[i], velocity_upper[i] = (-options.velocity_limits[n],
                                                        options.velocity_limits[n])
        notes = []
        if info.welded:
            notes.append(f"root link {info.welded!r} welded to the world")
        if info.added_actuators:
            notes.append(f"actuators added for joints {info.added_actuators}")
        notes.extend(info.notes)
        notes.extend(f"collision geometry dropped: {d}" for d in info.dropped)
        notes.extend(info.parser_messages)
        robot = cls(
            name=name,
            plant=plant,
            joint_names=names,
            viscous=vec(lambda j: j.default_damping_vector()),
            coulomb=np.array([info.coulomb.get(n, 0.0) for n in names], dtype=float),
            torque_lower=lower,
            torque_upper=upper,
            velocity_lower=velocity_lower,
            velocity_upper=velocity_upper,
            position_lower=vec(lambda j: j.position_lower_limits()),
            position_upper=vec(lambda j: j.position_upper_limits()),
            gear_ratio=gear,
            rotor_inertia=rotor,
            tool_frame=frame,
            urdf_text=(source.text or Path(source.path).read_text()) if source is not None
            and source.fmt == "urdf" else "",
            source=description,
            massless=bool(all_massless and massless),
            massless_links=tuple(massless),
            locked_joints=dict(info.locked),
            notes=tuple(notes),
            _model=source,
            _options=options,
            _file_data=file_data,
        )
        for field in ("viscous", "coulomb"):
            values = getattr(robot, field)
            bad = np.flatnonzero(~np.isfinite(values) | (values < 0))
            if bad.size:
                raise ValueError(f"joint {names[bad[0]]!r}: {field} friction must be finite and "
                                 f">= 0, got {values[bad[0]]}")
        for arr in ("viscous", "coulomb", "torque_lower", "torque_upper", "velocity_lower",
                    "velocity_upper", "position_lower", "position_upper", "gear_ratio",
                    "rotor_inertia"):
            getattr(robot, arr).setflags(write=False)
        return robot

    # ------------------------------------------------------------------ pickling
    def __reduce__(self):
        if self._model is None:
            raise TypeError(f"robot {self.name!r} was made from a finalized plant without "
                            "add_model= and cannot be pickled; ship a RobotSpec (drake_topt."
                            "robot.RobotSpec) or use Robot.from_plant(..., add_model=...)")
        overrides = {key: getattr(self._options, key) for key in OVERRIDES}
        overrides["torque_limits"] = {k: v[1] for k, v in overrides["torque_limits"].items()}
        overrides["joints"] = self._options.joints
        overrides["locked_joints"] = dict(self._options.locked_joints)
        # The arrays travel too: a robot changed after loading (``dataclasses.replace``) comes
        # back as it is, not as its file says.
        arrays = {key: np.array(getattr(self, key)) for key in _ARRAYS}
        return (_rebuild, (self._model, self._options.base, self.name, self.tool_frame,
                           bool(self.massless_links), overrides, self.joint_names, arrays,
                           self.notes))

    # ------------------------------------------------------------------ properties
    @property
    def num_joints(self) -> int:
        """Number of actuated joints ``n``."""
        return len(self.joint_names)

    @property
    def has_gears(self) -> bool:
        """True when the model gives gear ratios (so motor-side torques are meaningful)."""
        return bool(np.any(self.gear_ratio != 1.0))

    @property
    def motor_torque_upper(self) -> np.ndarray:
        """Motor-side torque limits ``R^-1 tau_max``, N m, motor side."""
        return self.torque_upper / np.abs(self.gear_ratio)

    def __repr__(self) -> str:
        return (f"Robot({self.name!r}, {self.num_joints} joints, tool frame {self.tool_frame!r}, "
                f"from {self.source})")

    # ------------------------------------------------------------------ plants
    def make_plant(self, builder=None, *, time_step: float = 0.0,
                   reflected_inertia: bool = True, joint_damping: bool = True):
        """A fresh plant of this robot, built from the same model source with the same base
        weld, actuators and overrides as :attr:`plant`.

        With a ``builder`` the plant is added with a ``SceneGraph`` (geometry registered), and
        collision meshes Drake cannot use (e.g. ``.stl``: Drake takes convex hulls of
        ``.obj``/``.vtk``/``.gltf`` only) are dropped with a logged note (``robot.notes`` of the
        planning plant does not list them; :func:`logging` ``drake_topt.robot`` does).

        Args:
            builder: a ``DiagramBuilder``; when given, ``(plant, scene_graph)`` is returned.
            time_step: plant time step, s (0 = continuous).
            reflected_inertia: keep the rotor inertia reflected into ``M``. Set False for a plant
                whose motors are modelled separately (the flexible-joint simulation).
            joint_damping: keep the joint damping (viscous friction) in the plant.

        Returns:
            the finalized plant, or ``(plant, scene_graph)`` when ``builder`` is given.

        Raises:
            ValueError: the robot was made from a finalized plant without ``add_model``.
        """
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant

        if self._model is None:
            raise ValueError(f"robot {self.name!r} was made from a finalized plant "
                             "(Robot.from_plant) without add_model=, and Drake cannot copy a "
                             "finalized plant; pass add_model=callable(plant) that adds the same "
                             "model, so the robot can build plants for simulation")
        if builder is not None:
            plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=time_step)
        else:
            plant, scene_graph = MultibodyPlant(time_step=time_step), None
        info = build_plant(self._model, self._options, plant, file_data=self._file_data,
                           scene_graph=builder is not None)
        for index in plant.GetJointActuatorIndices():
            actuator = plant.get_joint_actuator(index)
            if not reflected_inertia and actuator.joint().name() in self.joint_names:
                actuator.set_default_rotor_inertia(0.0)
        if not joint_damping:
            for mi in info.instances:
                for index in plant.GetJointIndices(mi):
                    joint = plant.get_joint(index)
                    if joint.num_velocities() == 1:
                        joint.set_default_damping_vector([0.0])
        plant.Finalize()
        names = tuple(j.name() for j in ordered_joints(plant, info.instances, self.source))
        if names != self.joint_names:
            raise ValueError(f"robot {self.name!r}: the rebuilt plant has joints {list(names)}, "
                             f"the robot {list(self.joint_names)}")
        return plant if builder is None else (plant, scene_graph)

    def check_joint_vector(self, value, what: str, *, positive: bool = False) -> np.ndarray:
        """Validate a per-joint vector argument; returns it as a float array of shape (n,)."""
        from drake_topt.validation import real_array

        arr = real_array(value, what)
        if arr.ndim == 0:
            arr = np.full(self.num_joints, float(arr))
        if arr.shape != (self.num_joints,):
            raise ValueError(f"{what} must have one entry per joint ({self.num_joints}), "
                             f"got shape {arr.shape}")
        bad = np.flatnonzero(~np.isfinite(arr) | ((arr <= 0) if positive else False))
        if bad.size:
            raise ValueError(f"{what}[{bad[0]}] (joint {self.joint_names[bad[0]]!r}) must be "
                             f"{'finite and > 0' if positive else 'finite'}, got {arr[bad[0]]}")
        return arr


def _plant_model_instance(plant, value):
    """``value`` (a ``ModelInstanceIndex`` or its int) as a model instance of ``plant``, else
    ``ValueError`` naming ``model_instance``."""
    from pydrake.multibody.tree import ModelInstanceIndex

    count = plant.num_model_instances()
    if isinstance(value, ModelInstanceIndex):
        index = int(value)
    elif isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)):
        index = int(value)
    else:
        index = None
    if index is None or not 0 <= index < count:
        raise ValueError(f"model_instance must be a ModelInstanceIndex of the plant (or its int, "
                         f"0 to {count - 1}), got {value!r}")
    return ModelInstanceIndex(index)


def _model_instance_index(i):
    from pydrake.multibody.tree import ModelInstanceIndex

    return ModelInstanceIndex(i)


#: The per-joint arrays of a robot (what a pickle carries besides the recipe).
_ARRAYS = ("viscous", "coulomb", "torque_lower", "torque_upper", "velocity_lower",
           "velocity_upper", "position_lower", "position_upper", "gear_ratio", "rotor_inertia")


def _rebuild(source, base, name, tool_frame, allow_massless, overrides, joint_names=None,
             arrays=None, notes=None):
    robot = Robot._load(source, name=name, base=base, tool_frame=tool_frame,
                        allow_massless=allow_massless,
                        **{k: (v or None) for k, v in overrides.items()})
    robot = dataclasses.replace(robot, notes=tuple(notes)) if notes is not None else robot
    if joint_names is not None and robot.joint_names != tuple(joint_names):
        raise ValueError(f"robot {name!r} ({robot.source}): the model now has the joints "
                         f"{list(robot.joint_names)}, the pickled robot had {list(joint_names)}")
    changed = {}
    for key, value in (arrays or {}).items():
        if not np.array_equal(getattr(robot, key), value):
            value = np.array(value, dtype=float)
            value.setflags(write=False)
            changed[key] = value
    return dataclasses.replace(robot, **changed) if changed else robot
