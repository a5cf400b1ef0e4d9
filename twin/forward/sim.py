"""MuJoCo side of the forward model: build the scene from the parameters, and a thin named wrapper.

`build_model(scene, params)` loads a scene (`scenes/dyno.xml` or `scenes/road.xml`) with `MjSpec`,
overwrites every number that has its home in `models/van/params.yaml`, and compiles it: with
`physics_only=True` the model the forward run steps (no geoms, sites, cameras, lights or sensors;
bodies keep the inertials the full compile inferred), else the full scene that videos render from the
run's saved trajectory. Both come from the one spec, so their physics cannot drift apart.
`DynoSim` owns the compiled `MjModel` / `MjData` and offers named accessors and setters in SI units
(dm_control `Physics` style), so no other module indexes `qpos` / `qvel` directly.

Model choices (see also the comments in the MJCF files and shared/reference/mujoco.md):

* Masses. The whole van's mass `vehicle.mass_kg` sits on the chassis slide: the chassis body carries
  it minus the seven spinning bodies (four wheels, rotor, gearbox output, carrier), which get a
  negligible mass of `SPIN_BODY_MASS_KG` each, so `body_subtreemass[chassis] == mass_kg`.
* Rotating inertias (`twin.physics.vehicle.rotating_inertias`). Each spinning body gets a tiny
  isotropic body inertia `eps` (positive, so the compiler accepts the body) and its joint the
  armature `J - eps`; the mass-matrix diagonal of the joint is then exactly `J`.
* Dyno inertia simulation. The rollers together supply, at the roller surface, the translating mass
  plus the two front wheels (which do not turn on a 2WD dyno): armature_total =
  (m + 2 J_wheel / r_wheel^2) R_roller^2, shared equally by the two linked rollers. With the rear
  wheels and the driveline this reproduces the road inertia gamma_m m of eq. 5 at the roller surface.
* Couplings are equality constraints with solref = (2 timestep, damping ratio of the file) and the
  stiff solimp of the file (0.9999, MuJoCo's maximum); their regularisation is rescaled to the
  coupled inertia by `rescale_coupling_weights` (without it the light shafts make them soft). The
  gear ratios are the polycoef of `gear_k`; the wheel radius enters `road_*` (road) and the
  tyre-slip tendons `tyre_slip_*` (dyno, with the roller radius read from the drum geom).

Loads applied from Python (all as `qfrc_applied` on one degree of freedom each, so the setters
never interfere; the traction motor is the only actuator):

* absorber: dyno - on the two roller hinges, half each; road - a force on `chassis_x`;
* wheel brakes: on the two rear-wheel hinges, half each;
* driveline loss: on the `gearbox_output` hinge.

Every value is applied as given, in the positive (forward-driving) direction of its joint: a torque
that resists forward motion is negative, the caller sets the sign.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from twin import names
from twin.config import VehicleParams
from twin.errors import SimulationError, TwinInputError, first_line as _first_line
from twin.physics import vehicle
from twin.physics.vehicle import rotating_inertias

SPIN_BODY_MASS_KG = 1e-3
"""Mass of each spinning body (wheels, rotor, shafts): negligible; the chassis carries the rest."""

SPIN_BODY_INERTIA_KG_M2 = 1e-6
"""Isotropic body inertia of each spinning body; the joint armature supplies the rest of J."""

_OBJ = {
    "body": mujoco.mjtObj.mjOBJ_BODY,
    "joint": mujoco.mjtObj.mjOBJ_JOINT,
    "geom": mujoco.mjtObj.mjOBJ_GEOM,
    "tendon": mujoco.mjtObj.mjOBJ_TENDON,
    "equality": mujoco.mjtObj.mjOBJ_EQUALITY,
    "actuator": mujoco.mjtObj.mjOBJ_ACTUATOR,
    "sensor": mujoco.mjtObj.mjOBJ_SENSOR,
    "camera": mujoco.mjtObj.mjOBJ_CAMERA,
}

_RENDER_ONLY = {"geom": "ngeom", "site": "nsite", "camera": "ncam", "light": "nlight", "sensor": "nsensor"}
"""What a physics-only model leaves out (element kind -> MjModel count)."""

_WARNING_TEXT = {
    mujoco.mjtWarning.mjWARN_INERTIA: "mass matrix not positive definite (an inertia is too small)",
    mujoco.mjtWarning.mjWARN_CONTACTFULL: "contact buffer full",
    mujoco.mjtWarning.mjWARN_CNSTRFULL: "constraint buffer full",
    mujoco.mjtWarning.mjWARN_BADQPOS: "position is NaN, infinite or huge: the simulation is unstable",
    mujoco.mjtWarning.mjWARN_BADQVEL: "velocity is NaN, infinite or huge: the simulation is unstable",
    mujoco.mjtWarning.mjWARN_BADQACC: "acceleration is NaN, infinite or huge: the simulation is unstable",
    mujoco.mjtWarning.mjWARN_BADCTRL: "a control input (motor torque) is NaN, infinite or huge",
}


@dataclass(frozen=True, slots=True)
class SceneInfo:
    """What `build_model` put into the compiled model, and the scene it came from.

    Attributes:
        path: the scene file.
        kind: "dyno" (rollers, strapped chassis) or "road" (the chassis runs).
        timestep_s: physics time step.
        gear_ratios: gearbox ratios, 1st gear first (gear k is the equality `gear_k`).
        final_drive_ratio: final-drive ratio.
        wheel_radius_m: tyre radius used in the wheel/road and wheel/roller couplings.
        roller_radius_m: dyno: the drum radius read from the scene; road: the wheel radius (the road
            acts as a "roller" of the wheel's radius, so absorber torques and roller angles stay
            meaningful there too).
        roller_armature_kg_m2: dyno: armature of each roller (the inertia simulation); road: 0.
        mass_kg: total mass of the van (sum of all bodies on the chassis slide).
        motor_torque_limit_nm: the motor actuator's |ctrl| limit.
    """

    path: Path
    kind: str
    timestep_s: float
    gear_ratios: tuple[float, ...]
    final_drive_ratio: float
    wheel_radius_m: float
    roller_radius_m: float
    roller_armature_kg_m2: float
    mass_kg: float
    motor_torque_limit_nm: float

    @property
    def is_dyno(self) -> bool:
        """True for a dyno scene."""
        return self.kind == "dyno"

    @property
    def n_gears(self) -> int:
        """Number of forward gears."""
        return len(self.gear_ratios)


@dataclass(frozen=True, slots=True)
class StateIndex:
    """qpos / qvel addresses of the joints a time-stepping loop reads every step (resolved by name).

    For hot loops that read `data.qpos` / `data.qvel` directly instead of calling the accessors.
    `distance_q` / `speed_v` address the roller (dyno; multiply by `distance_scale_m`) or the chassis
    slide (road; scale 1).
    """

    q_motor: int
    v_motor: int
    q_gbout: int
    q_wheel_l: int
    q_wheel_r: int
    v_wheel_l: int
    v_wheel_r: int
    distance_q: int
    speed_v: int
    distance_scale_m: float


@dataclass(frozen=True, slots=True)
class SimState:
    """A copy of everything `DynoSim.set_state` needs to reproduce a moment of a run."""

    time_s: float
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    qfrc_applied: np.ndarray
    eq_active: np.ndarray
    eq_data: np.ndarray
    qacc_warmstart: np.ndarray


# ------------------------------------------------------------------------------------------------
# building the model


def _find(spec: mujoco.MjSpec, kind: str, name: str):
    return getattr(spec, kind)(name)


def _has(spec: mujoco.MjSpec, items: tuple[tuple[str, str], ...]) -> bool:
    return any(_find(spec, kind, name) is not None for kind, name in items)


def _require(spec: mujoco.MjSpec, scene: str, kind: str, required: tuple[tuple[str, str], ...]) -> None:
    listing = "REQUIRED_DYNO" if kind == "dyno" else "REQUIRED_ROAD"
    for what, name in required:
        if _find(spec, what, name) is None:
            raise TwinInputError(f"scene '{scene}' has no {what} '{name}' (a {kind} scene needs every element "
                                 f"of twin.names.{listing})")


def _set_spin_inertia(spec: mujoco.MjSpec, joint_name: str, inertia_kg_m2: float) -> float:
    """Give the joint's body a tiny mass/inertia and the joint armature J - eps; returns the body mass."""
    joint = spec.joint(joint_name)
    body = joint.parent
    eps = min(SPIN_BODY_INERTIA_KG_M2, 1e-4 * inertia_kg_m2)
    body.explicitinertial = True
    body.mass = SPIN_BODY_MASS_KG
    body.ipos = [0.0, 0.0, 0.0]
    body.iquat = [1.0, 0.0, 0.0, 0.0]
    body.inertia = [eps, eps, eps]
    body.fullinertia = [math.nan, 0.0, 0.0, 0.0, 0.0, 0.0]
    joint.armature = inertia_kg_m2 - eps
    return SPIN_BODY_MASS_KG


def _set_polycoef(eq, a1: float) -> None:
    """Joint equality joint1 = a1 * joint2 (a0 = 0, no higher terms)."""
    data = np.array(eq.data, dtype=float)
    data[0:5] = [0.0, a1, 0.0, 0.0, 0.0]
    eq.data = data


def _rebuild_tyre_tendon(spec: mujoco.MjSpec, scene: str, tendon_name: str, wheel: str, roller: str,
                         wheel_radius_m: float, roller_radius_m: float) -> None:
    """tyre slip = chassis_x - r_wheel * wheel + R_roller * roller (MjsWrap.coef is read-only: re-create)."""
    old = spec.tendon(tendon_name)
    joints = [w.target.name if w.target is not None else "" for w in old.path]
    if sorted(joints) != sorted([names.CHASSIS_X, wheel, roller]):
        raise TwinInputError(f"scene '{scene}': tendon '{tendon_name}' must be a fixed tendon over the joints "
                             f"{names.CHASSIS_X}, {wheel}, {roller}, got {joints}")
    spec.delete(old)
    new = spec.add_tendon(name=tendon_name)
    new.wrap_joint(names.CHASSIS_X, 1.0)
    new.wrap_joint(wheel, -wheel_radius_m)
    new.wrap_joint(roller, roller_radius_m)


def rescale_coupling_weights(model: mujoco.MjModel) -> None:
    """Make the soft couplings as stiff relative to the coupled inertia as the solimp says.

    MuJoCo scales the compliance of each constraint row by a diagonal approximation built from
    `dof_invweight0` / `tendon_invweight0`, the inverse inertias of the *uncoupled* joints at qpos0.
    A light shaft (gearbox output 0.001, carrier 0.002 kg m^2) coupled to the wheels and the
    translating mass then makes every row through it soft by the inertia ratio (~1e5): under a
    40 N m step from rest the motor/wheel ratio was still 14 % off after 20 ms (2 ms steps, solimp
    0.9999; 1000 % with solimp 0.99). Here the inverse weights of
    the coupled joints are replaced by those of the rigidly coupled system (with the equalities
    active at qpos0, i.e. 1st gear): diag of N (N' M N)^-1 N', N = null space of the equality
    Jacobian; a joint the couplings hold still (the strapped chassis) keeps its own weight, and
    the fixed tendons get sum(coef^2 * dof weight). Measured effect: ratio error 1.7e-6 after
    20 ms instead of 0.14, same cost per step.

    `mj_setConst` recomputes these fields: call this again after it.
    """
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    nv = model.nv
    rows = [r for r in range(data.nefc) if data.efc_type[r] == mujoco.mjtConstraint.mjCNSTR_EQUALITY]
    if not rows:
        return
    if mujoco.mj_isSparse(model):
        jac = np.zeros((data.nefc, nv))
        mujoco.mju_sparse2dense(jac, data.efc_J, data.efc_J_rownnz, data.efc_J_rowadr, data.efc_J_colind)
    else:
        jac = np.array(data.efc_J[: data.nefc * nv]).reshape(data.nefc, nv)
    jac = jac[rows]
    mass = np.zeros((nv, nv))
    mujoco.mj_fullM(model, data, mass)
    _, sv, vt = np.linalg.svd(jac)
    rank = int(np.sum(sv > 1e-12 * sv[0]))
    null = vt[rank:].T
    weights = np.diag(null @ np.linalg.solve(null.T @ mass @ null, null.T))
    coupled = np.flatnonzero(np.any(jac != 0.0, axis=0))
    for i in coupled:
        w = float(weights[i])
        if 1e-9 * model.dof_invweight0[i] < w < model.dof_invweight0[i]:
            model.dof_invweight0[i] = w
    for t in range(model.ntendon):
        adr, num = int(model.tendon_adr[t]), int(model.tendon_num[t])
        if num and np.all(model.wrap_type[adr: adr + num] == mujoco.mjtWrap.mjWRAP_JOINT):
            total = 0.0
            for w in range(adr, adr + num):
                total += model.wrap_prm[w] ** 2 * model.dof_invweight0[model.jnt_dofadr[model.wrap_objid[w]]]
            model.tendon_invweight0[t] = total


def _compile_physics_only(spec: mujoco.MjSpec, full: mujoco.MjModel) -> mujoco.MjModel:
    """Recompile `spec` without geoms, sites, cameras, lights and sensors.

    Every body first gets, as an explicit inertial, exactly what the full compile inferred from its
    geoms (mass, centre of mass, principal axes and moments), so the physics cannot differ; the
    rest only costs time in every step (`mj_kinematics` places each geom, camera and light).
    """
    for body in spec.bodies:
        if body.parent is None or body.name == "world":
            continue
        b = full.body(body.name)
        body.explicitinertial = True
        body.mass = float(b.mass[0])
        body.ipos = b.ipos.copy()
        body.iquat = b.iquat.copy()
        body.inertia = b.inertia.copy()
        body.fullinertia = [math.nan, 0.0, 0.0, 0.0, 0.0, 0.0]
    for items in (spec.sensors, spec.cameras, spec.lights, spec.geoms, spec.sites):
        for item in list(items):
            spec.delete(item)
    return spec.compile()


def read_scene_spec(scene_path: str | Path) -> tuple[mujoco.MjSpec, Path]:
    """The MjSpec of a scene (a shipped scene's name, 'dyno' or 'road', or an MJCF path) and its path,
    uncompiled; TwinInputError when the file does not exist or is not valid MJCF."""
    from twin.resources import scene_path as _resolve_scene

    path = _resolve_scene(scene_path)
    if not path.is_file():
        raise TwinInputError(f"scene '{path}' does not exist")
    if path.suffix.lower() != ".xml":  # MuJoCo picks its MJCF decoder by the extension (else it prints a warning)
        raise TwinInputError(f"scene '{path.name}' is not an MJCF file: its name must end in .xml")
    try:
        return mujoco.MjSpec.from_file(str(path)), path
    except ValueError as exc:
        raise TwinInputError(f"scene '{path.name}' is not valid MJCF: {_first_line(exc)}") from None


def build_model(scene_path: str | Path, params: VehicleParams, *, physics_only: bool = False,
                keep_spec: list | None = None) -> tuple[mujoco.MjModel, SceneInfo]:
    """Load a scene, overwrite every number that has its home in the parameters, compile it.

    Args:
        scene_path: `scenes/dyno.xml`, `scenes/road.xml` or another scene with the names of
            `twin.names.REQUIRED_DYNO` / `REQUIRED_ROAD` (a scene with roller joints is a dyno scene).
        params: the vehicle parameters.
        physics_only: compile the physics model the forward run steps: the same bodies, joints,
            masses, inertias, tendons, equalities, actuator and options, without what only the eye
            needs (geoms, sites, cameras, lights, sensors). False: the full scene, for rendering.
        keep_spec: a list to which the edited and compiled full-scene `MjSpec` is appended
            (`export_mjcf` writes it as MJCF).

    Returns:
        The compiled model and what was put into it.

    Raises:
        TwinInputError: the file does not exist, is not valid MJCF, does not compile, or lacks an
            element the wrapper needs (the message names it).
    """
    spec, path = read_scene_spec(scene_path)
    scene = path.name

    is_dyno = _has(spec, names.DYNO_MARKERS)
    is_road = _has(spec, names.ROAD_MARKERS)
    if is_dyno and is_road:
        raise TwinInputError(f"scene '{scene}' mixes dyno elements (rollers, strap) with road couplings "
                             f"({', '.join(names.ROAD_COUPLES)}); it must be one or the other")
    if not (is_dyno or is_road):
        raise TwinInputError(f"scene '{scene}' is neither a dyno scene (no joint '{names.ROLLER_RL_SPIN}') nor a "
                             f"road scene (no equality '{names.ROAD_RL}')")
    kind = "dyno" if is_dyno else "road"
    _require(spec, scene, kind, names.REQUIRED_DYNO if is_dyno else names.REQUIRED_ROAD)

    ratios = tuple(float(r) for r in params.driveline.gear_ratios)
    for k in range(1, len(ratios) + 1):
        if spec.equality(names.gear_equality(k)) is None:
            raise TwinInputError(f"scene '{scene}' has no equality '{names.gear_equality(k)}' (the parameters "
                                 f"list {len(ratios)} gears)")
    dt = float(params.simulation.timestep_s)
    r_w = float(params.vehicle.wheel_radius_m)
    m_total = float(params.vehicle.mass_kg)
    inertias = rotating_inertias(params)

    # time step and the stiff couplings: solref[0] = 2 dt (the refsafe minimum)
    spec.option.timestep = dt
    spec.default.equality.solref = [2.0 * dt, spec.default.equality.solref[1]]
    for eq in spec.equalities:
        eq.solref = [2.0 * dt, eq.solref[1]]

    # gears: ratio k in gear_k; 1st gear engaged at the start; gear pairs beyond the parameters' count off
    k = 1
    while (eq := spec.equality(names.gear_equality(k))) is not None:
        if k <= len(ratios):
            _set_polycoef(eq, ratios[k - 1])
        eq.active = k == 1
        k += 1
    _set_polycoef(spec.equality(names.FINAL_DRIVE), float(params.driveline.final_drive_ratio))

    # masses and spin-axis inertias
    spin_mass = 0.0
    for joint in names.WHEEL_SPIN_JOINTS:
        spin_mass += _set_spin_inertia(spec, joint, inertias.wheel_each_kg_m2)
    spin_mass += _set_spin_inertia(spec, names.MOTOR_ROTOR, inertias.motor_side_kg_m2)
    spin_mass += _set_spin_inertia(spec, names.GEARBOX_OUTPUT, inertias.gearbox_output_kg_m2)
    spin_mass += _set_spin_inertia(spec, names.DIFF_CARRIER, inertias.carrier_kg_m2)
    chassis = spec.body(names.CHASSIS)
    chassis.explicitinertial = True
    chassis.mass = m_total - spin_mass

    # traction motor: ctrl = torque [N m], limited by the envelope
    t_max = max(float(params.motor.peak_torque_nm), float(params.motor.regen_peak_torque_nm))
    motor = spec.actuator(names.MOTOR_TRACTION)
    motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    motor.ctrlrange = [-t_max, t_max]
    gear = np.zeros(6)
    gear[0] = 1.0
    motor.gear = gear

    roller_armature = 0.0
    if is_dyno:
        radii = []
        for geom_name in names.ROLLER_DRUMS:
            geom = spec.geom(geom_name)
            if geom.type != mujoco.mjtGeom.mjGEOM_CYLINDER:
                raise TwinInputError(f"scene '{scene}': geom '{geom_name}' must be a cylinder (the roller drum)")
            radii.append(float(geom.size[0]))
        r_roller = radii[0]
        if not r_roller > 0.0 or abs(radii[1] - r_roller) > 1e-9 * r_roller:
            raise TwinInputError(f"scene '{scene}': the roller drums must have one positive radius, got "
                                 f"{radii[0]} and {radii[1]} m")
        # inertia simulation: translating mass + the two standing front wheels, at the roller surface
        total = vehicle.roller_simulated_mass_kg(m_total, inertias.wheel_each_kg_m2, r_w) * r_roller**2
        roller_armature = 0.5 * total
        for joint in names.ROLLER_JOINTS:
            _set_spin_inertia(spec, joint, roller_armature)
        for tendon, wheel, roller in zip(names.TYRE_SLIP_TENDONS, names.DRIVEN_WHEEL_JOINTS, names.ROLLER_JOINTS,
                                         strict=True):
            _rebuild_tyre_tendon(spec, scene, tendon, wheel, roller, r_w, r_roller)
    else:
        r_roller = r_w
        for eq_name in names.ROAD_COUPLES:
            _set_polycoef(spec.equality(eq_name), r_w)

    try:
        model = spec.compile()
    except ValueError as exc:
        raise TwinInputError(f"scene '{scene}' does not compile: {_first_line(exc)}") from None
    if keep_spec is not None:
        keep_spec.append(spec)
    if physics_only:
        model = _compile_physics_only(spec, model)

    rescale_coupling_weights(model)
    chassis_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, names.CHASSIS)
    got = float(model.body_subtreemass[chassis_id])
    if abs(got - m_total) > 1e-9 * m_total:
        raise TwinInputError(f"scene '{scene}': the bodies on the chassis weigh {got:.6g} kg, the parameters say "
                             f"{m_total:.6g} kg (only the van's own spinning bodies may hang on the chassis)")
    info = SceneInfo(path=path, kind=kind, timestep_s=dt, gear_ratios=ratios,
                     final_drive_ratio=float(params.driveline.final_drive_ratio), wheel_radius_m=r_w,
                     roller_radius_m=r_roller, roller_armature_kg_m2=roller_armature, mass_kg=m_total,
                     motor_torque_limit_nm=t_max)
    return model, info


# ------------------------------------------------------------------------------------------------
# the wrapper


class DynoSim:
    """The compiled van scene (dyno or road) with named, SI-unit accessors.

    All ids and state indices are resolved once here; the accessors read `qpos` / `qvel` at int
    indices and allocate nothing but the returned float (or pair of floats).
    """

    def __init__(self, model: mujoco.MjModel, info: SceneInfo) -> None:
        """Wrap a model made by `build_model`.

        Raises:
            TwinInputError: a name of `twin.names.REQUIRED_DYNO` / `REQUIRED_ROAD` is missing.
        """
        self.model = model
        self.info = info
        self.data = mujoco.MjData(model)
        m = model
        required = names.REQUIRED_DYNO if info.is_dyno else names.REQUIRED_ROAD

        def oid(kind: str, name: str) -> int:
            i = mujoco.mj_name2id(m, _OBJ[kind], name)
            if i < 0:
                raise TwinInputError(f"model of scene '{info.path.name}' has no {kind} '{name}'")
            return i

        for kind, name in required:
            if kind in _RENDER_ONLY and getattr(m, _RENDER_ONLY[kind]) == 0:
                continue  # a physics-only model (build_model checked the scene for them)
            oid(kind, name)

        def joint(name: str) -> tuple[int, int]:
            j = oid("joint", name)
            return int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])

        self._q_x, self._v_x = joint(names.CHASSIS_X)
        self._q_motor, self._v_motor = joint(names.MOTOR_ROTOR)
        self._q_gbout, self._v_gbout = joint(names.GEARBOX_OUTPUT)
        self._q_carrier, self._v_carrier = joint(names.DIFF_CARRIER)
        self._q_wrl, self._v_wrl = joint(names.WHEEL_RL_SPIN)
        self._q_wrr, self._v_wrr = joint(names.WHEEL_RR_SPIN)
        self._act_motor = oid("actuator", names.MOTOR_TRACTION)
        self._gear_eq = tuple(oid("equality", names.gear_equality(k)) for k in range(1, info.n_gears + 1))
        # every gear pair in the model (a scene may have more than the parameters use)
        all_gears = []
        k = 1
        while (e := mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, names.gear_equality(k))) >= 0:
            all_gears.append(e)
            k += 1
        self._all_gear_eq = tuple(all_gears)
        self._ratios = info.gear_ratios
        self._final = info.final_drive_ratio
        self._r_roller = info.roller_radius_m
        self._r_wheel = info.wheel_radius_m
        if info.is_dyno:
            self._q_roller, self._v_roller = joint(names.ROLLER_RL_SPIN)
            self._q_roller_r, self._v_roller_r = joint(names.ROLLER_RR_SPIN)
            self._strap = oid("equality", names.STRAP)
        else:
            self._q_roller = self._v_roller = self._q_roller_r = self._v_roller_r = -1
            self._strap = -1
        self._strap_row = 0
        self._eq_data0 = np.array(m.eq_data, copy=True)
        self._qpos0_motor = float(m.qpos0[self._q_motor])
        self._qpos0_gbout = float(m.qpos0[self._q_gbout])
        # views (MjData never reallocates them)
        d = self.data
        self._qpos = d.qpos
        self._qvel = d.qvel
        self._ctrl = d.ctrl
        self._qfrc = d.qfrc_applied
        self._eq_active = d.eq_active
        self._warn = d.warning.number
        self._warn_seen = np.zeros_like(self._warn)
        self._warn_seen_b = self._warn_seen.tobytes()
        self._mv = np.zeros(m.nv)
        self._gear = self._gear_from_eq_active()

    @classmethod
    def from_scene(cls, scene_path: str | Path, params: VehicleParams, *, physics_only: bool = True) -> DynoSim:
        """`build_model` + wrap; by default the physics-only model (nothing to render, cheaper steps)."""
        model, info = build_model(scene_path, params, physics_only=physics_only)
        return cls(model, info)

    # -------------------------------------------------------------------------------------------
    # general

    @property
    def kind(self) -> str:
        """'dyno' or 'road'."""
        return self.info.kind

    @property
    def time_s(self) -> float:
        """Simulation time."""
        return float(self.data.time)

    @property
    def timestep_s(self) -> float:
        """Physics time step."""
        return float(self.model.opt.timestep)

    @property
    def index(self) -> StateIndex:
        """Named qpos/qvel addresses for hot loops (see `StateIndex`)."""
        if self._q_roller >= 0:
            dq, sv, scale = self._q_roller, self._v_roller, self._r_roller
        else:
            dq, sv, scale = self._q_x, self._v_x, 1.0
        return StateIndex(q_motor=self._q_motor, v_motor=self._v_motor, q_gbout=self._q_gbout,
                          q_wheel_l=self._q_wrl, q_wheel_r=self._q_wrr, v_wheel_l=self._v_wrl,
                          v_wheel_r=self._v_wrr, distance_q=dq, speed_v=sv, distance_scale_m=scale)

    STATE_FIELDS = ("speed_mps", "distance_m", "motor_speed_rad_s", "motor_angle_rad", "gearbox_output_angle_rad",
                    "wheel_speed_left_rad_s", "wheel_speed_right_rad_s", "wheel_angle_left_rad",
                    "wheel_angle_right_rad")
    """What `state_reader`'s function returns, in this order (the named accessors' quantities)."""

    def state_reader(self) -> Callable[[], tuple[float, ...]]:
        """A function that reads, in one pass over `qpos` / `qvel`, the state a control loop needs.

        It returns plain floats in the order of `STATE_FIELDS`: `vehicle_speed_mps`, `distance_m`,
        `motor_speed_rad_s`, `motor_angle_rad`, `gearbox_output_angle_rad`, `wheel_speed_rad_s`
        (left, right) and `wheel_angle_rad` (left, right); the addresses are resolved once here.
        """
        qpos, qvel = self._qpos, self._qvel
        if self._q_roller >= 0:
            dq, sv, scale = self._q_roller, self._v_roller, self._r_roller
        else:
            dq, sv, scale = self._q_x, self._v_x, 1.0
        qm, vm, qg = self._q_motor, self._v_motor, self._q_gbout
        qwl, qwr, vwl, vwr = self._q_wrl, self._q_wrr, self._v_wrl, self._v_wrr

        def read() -> tuple[float, ...]:
            qp = qpos.tolist()
            qv = qvel.tolist()
            return (scale * qv[sv], scale * qp[dq], qv[vm], qp[qm], qp[qg], qv[vwl], qv[vwr], qp[qwl], qp[qwr])

        return read

    def apply_loads(self, motor_torque_nm: float, driveline_loss_torque_nm: float, wheel_brake_torque_nm: float,
                    absorber_force_n: float) -> None:
        """All four loads of a control step at once: the same as `set_motor_torque_nm`,
        `set_driveline_loss_torque_nm`, `set_wheel_brake_torque_nm` and `set_absorber_force_n`."""
        self._ctrl[self._act_motor] = motor_torque_nm
        q = self._qfrc
        q[self._v_gbout] = driveline_loss_torque_nm
        half = 0.5 * wheel_brake_torque_nm
        q[self._v_wrl] = half
        q[self._v_wrr] = half
        if self._v_roller >= 0:
            half = 0.5 * (absorber_force_n * self._r_roller)
            q[self._v_roller] = half
            q[self._v_roller_r] = half
        else:
            q[self._v_x] = absorber_force_n

    @property
    def roller_radius_m(self) -> float:
        """Drum radius on the dyno; the wheel radius on the road (see `SceneInfo`)."""
        return self._r_roller

    def step(self, nstep: int = 1) -> None:
        """Advance `nstep` physics steps (one `mj_step` call), then check MuJoCo's warnings.

        Raises:
            SimulationError: MuJoCo raised a warning (instability, bad acceleration, ...) during the steps.
        """
        t0 = self.data.time
        mujoco.mj_step(self.model, self.data, nstep)
        if self._warn.tobytes() != self._warn_seen_b:  # cheaper than .any() in the hot loop
            self._check_warnings(t0, nstep)

    def _check_warnings(self, t0: float, nstep: int) -> None:
        new = np.flatnonzero(self._warn != self._warn_seen)
        if new.size == 0:
            return
        self._warn_seen[:] = self._warn
        self._warn_seen_b = self._warn_seen.tobytes()
        t = self.data.time
        if t < t0:  # the data were auto-reset by MuJoCo
            t = t0 + nstep * self.model.opt.timestep
        parts = []
        for i in new:
            w = mujoco.mjtWarning(int(i))
            info = int(self.data.warning[int(i)].lastinfo)
            parts.append(f"{w.name} ({_WARNING_TEXT.get(w, 'warning')}; info {info})")
        raise SimulationError(f"t = {t:.2f} s: {'; '.join(parts)}, in the {nstep} step(s) from t = {t0:.2f} s")

    def reset(self) -> None:
        """Back to the initial state: at rest, 1st gear (the model's eq_active0), no loads."""
        mujoco.mj_resetData(self.model, self.data)
        self.model.eq_data[:] = self._eq_data0
        self._warn_seen[:] = 0
        self._warn_seen_b = self._warn_seen.tobytes()
        self._strap_row = 0
        self._gear = self._gear_from_eq_active()

    def forward(self) -> None:
        """`mj_forward`: make the derived quantities (positions, sensors) match the state, e.g. to render."""
        mujoco.mj_forward(self.model, self.data)

    def get_state(self) -> SimState:
        """A copy of the state (time, qpos, qvel, controls, applied forces, gear couplings, warm start)."""
        d = self.data
        return SimState(time_s=float(d.time), qpos=d.qpos.copy(), qvel=d.qvel.copy(), ctrl=d.ctrl.copy(),
                        qfrc_applied=d.qfrc_applied.copy(), eq_active=d.eq_active.copy(),
                        eq_data=self.model.eq_data.copy(), qacc_warmstart=d.qacc_warmstart.copy())

    def set_state(self, state: SimState) -> None:
        """Restore a state from `get_state` (and run `mj_forward` so that it can be rendered)."""
        d = self.data
        d.time = state.time_s
        d.qpos[:] = state.qpos
        d.qvel[:] = state.qvel
        d.ctrl[:] = state.ctrl
        d.qfrc_applied[:] = state.qfrc_applied
        d.eq_active[:] = state.eq_active
        self.model.eq_data[:] = state.eq_data
        d.qacc_warmstart[:] = state.qacc_warmstart  # the solver's start point: needed for a bit-exact replay
        self._gear = self._gear_from_eq_active()
        mujoco.mj_forward(self.model, d)

    # -------------------------------------------------------------------------------------------
    # speeds [m/s, rad/s] and angles [m, rad]; positive = driving forward

    def vehicle_speed_mps(self) -> float:
        """Dyno: roller surface speed R_roller * omega_roller; road: chassis speed."""
        if self._v_roller >= 0:
            return self._r_roller * float(self._qvel[self._v_roller])
        return float(self._qvel[self._v_x])

    def distance_m(self) -> float:
        """Distance driven: roller surface travel on the dyno, chassis position on the road."""
        if self._q_roller >= 0:
            return self._r_roller * float(self._qpos[self._q_roller])
        return float(self._qpos[self._q_x])

    def chassis_speed_mps(self) -> float:
        """Speed of the chassis slide (about 0 on the dyno, where the strap holds it)."""
        return float(self._qvel[self._v_x])

    def wheel_speed_rad_s(self) -> tuple[float, float]:
        """(left, right) rear (driven) wheel speeds."""
        return float(self._qvel[self._v_wrl]), float(self._qvel[self._v_wrr])

    def motor_speed_rad_s(self) -> float:
        """Rotor speed."""
        return float(self._qvel[self._v_motor])

    def gearbox_output_speed_rad_s(self) -> float:
        """Gearbox output (propshaft) speed."""
        return float(self._qvel[self._v_gbout])

    def carrier_speed_rad_s(self) -> float:
        """Differential carrier speed."""
        return float(self._qvel[self._v_carrier])

    def roller_speed_rad_s(self) -> float:
        """Roller speed (dyno); on the road the vehicle speed over the wheel radius."""
        if self._v_roller >= 0:
            return float(self._qvel[self._v_roller])
        return float(self._qvel[self._v_x]) / self._r_roller

    def wheel_angle_rad(self) -> tuple[float, float]:
        """(left, right) rear wheel angles."""
        return float(self._qpos[self._q_wrl]), float(self._qpos[self._q_wrr])

    def motor_angle_rad(self) -> float:
        """Rotor angle."""
        return float(self._qpos[self._q_motor])

    def gearbox_output_angle_rad(self) -> float:
        """Gearbox output angle."""
        return float(self._qpos[self._q_gbout])

    def carrier_angle_rad(self) -> float:
        """Carrier angle."""
        return float(self._qpos[self._q_carrier])

    def roller_angle_rad(self) -> float:
        """Roller angle (dyno); on the road the chassis position over the wheel radius."""
        if self._q_roller >= 0:
            return float(self._qpos[self._q_roller])
        return float(self._qpos[self._q_x]) / self._r_roller

    def chassis_position_m(self) -> float:
        """Position of the chassis slide."""
        return float(self._qpos[self._q_x])

    # -------------------------------------------------------------------------------------------
    # forces and energy

    def restraint_force_n(self) -> float:
        """Force the van exerts on its strap, positive when it pulls forward (dyno); 0 on the road.

        It is minus the strap constraint force on `chassis_x`, taken from the last step's solution.
        """
        if self._strap < 0:
            return 0.0
        d = self.data
        r = self._strap_row
        if not (r < d.nefc and d.efc_id[r] == self._strap and d.efc_type[r] == mujoco.mjtConstraint.mjCNSTR_EQUALITY):
            rows = np.flatnonzero((d.efc_id[: d.nefc] == self._strap)
                                  & (d.efc_type[: d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY))
            if rows.size == 0:
                return 0.0  # before the first step
            r = self._strap_row = int(rows[0])
        return -float(d.efc_force[r])

    def kinetic_energy_j(self) -> float:
        """Kinetic energy 1/2 qvel' M qvel with M computed for the current qpos (armature included).

        `d.energy` would lag `mj_step` by one step (mujoco.md), so M is rebuilt here
        (kinematics, com positions, mass matrix), which does not affect the next step.
        """
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_makeM(m, d)
        mujoco.mj_mulM(m, d, self._mv, d.qvel)
        return 0.5 * float(np.dot(d.qvel, self._mv))

    # -------------------------------------------------------------------------------------------
    # loads (applied as given along the joint's forward direction; the caller sets the sign)

    def set_motor_torque_nm(self, torque_nm: float) -> None:
        """Motor torque on the rotor (the actuator clamps it to +-motor_torque_limit_nm)."""
        self._ctrl[self._act_motor] = torque_nm

    def motor_torque_nm(self) -> float:
        """The motor torque that acts (after the actuator's clamp), from the last step."""
        return float(self.data.actuator_force[self._act_motor])

    def set_absorber_torque_nm(self, torque_nm: float) -> None:
        """Dyno absorber torque, total over the two rollers (half on each roller hinge).

        On the road: the force torque / wheel radius on the chassis (the road as a roller of the
        wheel's radius, see `roller_radius_m`).
        """
        if self._v_roller >= 0:
            half = 0.5 * torque_nm
            self._qfrc[self._v_roller] = half
            self._qfrc[self._v_roller_r] = half
        else:
            self._qfrc[self._v_x] = torque_nm / self._r_roller

    def set_absorber_force_n(self, force_n: float) -> None:
        """Absorber force at the roller surface (dyno: torque force * R_roller) or on the chassis (road)."""
        if self._v_roller >= 0:
            self.set_absorber_torque_nm(force_n * self._r_roller)
        else:
            self._qfrc[self._v_x] = force_n

    def set_wheel_brake_torque_nm(self, torque_nm: float) -> None:
        """Friction-brake torque, total over the two driven (rear) wheels, half on each wheel hinge."""
        half = 0.5 * torque_nm
        self._qfrc[self._v_wrl] = half
        self._qfrc[self._v_wrr] = half

    def set_driveline_loss_torque_nm(self, torque_nm: float) -> None:
        """Driveline loss torque on the gearbox output shaft."""
        self._qfrc[self._v_gbout] = torque_nm

    # -------------------------------------------------------------------------------------------
    # gears

    def _gear_from_eq_active(self) -> int:
        active = [k + 1 for k, e in enumerate(self._gear_eq) if self._eq_active[e]]
        return active[0] if len(active) == 1 else 0

    @property
    def engaged_gear(self) -> int:
        """The engaged gear, 1 = 1st; 0 = neutral."""
        return self._gear

    def total_ratio(self) -> float:
        """Overall motor-to-wheel ratio of the engaged gear (0 in neutral)."""
        if self._gear == 0:
            return 0.0
        return self._ratios[self._gear - 1] * self._final

    def disengage(self) -> None:
        """Neutral: every gear pair off (the rotor turns freely)."""
        for e in self._all_gear_eq:
            self._eq_active[e] = False
        self._gear = 0

    def engage(self, gear: int, sync: bool = True) -> float:
        """Engage a gear (0 = neutral) at the current angles.

        The new gear's coupling is re-zeroed (`eq_data[id, 0]`) so that it holds at the present
        rotor and gearbox-output angles; with `sync`, the rotor speed is first set to
        ratio x gearbox-output speed, as an ideal synchroniser would.

        Args:
            gear: 1..n_gears, or 0 for neutral.
            sync: synchronise the rotor speed before engaging.

        Returns:
            The kinetic-energy change caused by the synchronisation [J] (negative = energy removed);
            0 without `sync`, for neutral, or when the gear is already engaged.

        Raises:
            TwinInputError: no such gear.
        """
        n = len(self._ratios)
        if not isinstance(gear, (int, np.integer)) or not 0 <= gear <= n:
            raise TwinInputError(f"gear {gear!r} does not exist (the gearbox has {n} gears; 0 = neutral)")
        gear = int(gear)
        if gear == self._gear:
            return 0.0
        self.disengage()
        if gear == 0:
            return 0.0
        e = self._gear_eq[gear - 1]
        ratio = self._ratios[gear - 1]
        q_m = float(self._qpos[self._q_motor]) - self._qpos0_motor
        q_g = float(self._qpos[self._q_gbout]) - self._qpos0_gbout
        self.model.eq_data[e, 0] = q_m - ratio * q_g
        energy = 0.0
        if sync:
            before = self.kinetic_energy_j()
            self._qvel[self._v_motor] = ratio * float(self._qvel[self._v_gbout])
            energy = self.kinetic_energy_j() - before
        self._eq_active[e] = True
        self._gear = gear
        return energy


EXPORT_NOTE = """ Written by `twin model --export`: the scene {scene} with every number of the parameter file
     applied and the compiled model's options (time step {dt:g} s, the integrator and the solver of the scene).
     Open it with: python -m mujoco.viewer --mjcf FILE.xml
     The forward run steps the same bodies, joints, masses, inertias, tendons, equalities and options
     without the geoms, sites, cameras and lights; after compiling, it also replaces the couplings'
     inverse weights (dof_invweight0, tendon_invweight0) by those of the coupled system
     (twin.forward.sim.rescale_coupling_weights), a compiled field MJCF cannot express. MuJoCo writes
     the numbers with 6 significant digits: the forward run uses them unrounded (5e-6 relative at most). """


def export_mjcf(scene_path: str | Path, params: VehicleParams) -> str:
    """The MJCF of the model the forward run steps: the scene with the parameters applied (as
    `build_model` applies them), written back by MuJoCo (`MjSpec.to_xml`) with a comment on what the
    run does beyond it. The text is checked: it compiles again, with the same options."""
    kept: list = []
    model, info = build_model(scene_path, params, keep_spec=kept)
    xml = kept[0].to_xml()
    head, sep, rest = xml.partition("<mujoco")
    note = EXPORT_NOTE.format(scene=info.path.name, dt=info.timestep_s)
    xml = f"{head}<!--{note}-->\n{sep}{rest}"
    again = mujoco.MjModel.from_xml_string(xml)
    if again.opt.timestep != model.opt.timestep or again.opt.integrator != model.opt.integrator:
        raise RuntimeError("the exported MJCF does not keep the compiled model's options")
    return xml
