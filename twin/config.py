"""Vehicle and run parameters: frozen dataclasses, the YAML loader and its validator.

Data only, no equations: derived quantities (road-load coefficients, rotating inertias) are computed by
the functions in `twin.physics`. The YAML file (`models/van/params.yaml`) is nested by component, one
dataclass per section; unknown keys, missing keys, wrong types and physically meaningless values are
rejected with the key's dotted path in the message (`driveline.gearbox_efficiency must be in (0, 1],
got 1.5`). Overrides (`--set driveline.final_drive_ratio=3.54`, `--fr 3.54`) are applied to the raw
mapping before validation, so they are checked exactly like the file.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from twin.errors import TwinInputError, param

SCHEMA_VERSION = 1


def _rng(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
         hi_open: bool = False, default: Any = dataclasses.MISSING) -> Any:
    """A dataclass field whose numeric value (or every element) must lie in the given range."""
    return field(default=default, metadata={"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open})


def _positive(**kw: Any) -> Any:
    return _rng(0.0, lo_open=True, **kw)


def _fraction(**kw: Any) -> Any:
    return _rng(0.0, 1.0, lo_open=True, **kw)


@dataclass(frozen=True, slots=True)
class Environment:
    """Ambient constants."""

    gravity_mps2: float = _positive()
    air_density_kg_m3: float = _positive()


@dataclass(frozen=True, slots=True)
class Vehicle:
    """Chassis, body and tyres; the mass-factor coefficients of the paper's eq. 5."""

    mass_kg: float = _positive()
    wheel_radius_m: float = _positive()
    frontal_area_m2: float = _positive()
    drag_coef: float = _rng(0.0)
    rolling_resistance_coef: float = _rng(0.0, 0.5)
    mass_factor_wheels: float = _rng(1.0, 2.0)
    mass_factor_motor_coef: float = _rng(0.0, 0.1)
    driver_mass_kg: float = _rng(0.0)

    def _check(self, path: str) -> None:
        if not self.driver_mass_kg < self.mass_kg:
            raise TwinInputError(f"{path}.driver_mass_kg ({self.driver_mass_kg:g}) must be below "
                                 f"{path}.mass_kg ({self.mass_kg:g})")


@dataclass(frozen=True, slots=True)
class RoadLoad:
    """Dyno road-load coefficients F = f0 + f1 v + f2 v^2; None = derive from the vehicle data."""

    f0_n: float | None = _rng(0.0)
    f1_n_per_mps: float | None = _rng(0.0)
    f2_n_per_mps2: float | None = _rng(0.0)


@dataclass(frozen=True, slots=True)
class Driveline:
    """Gearbox and final drive."""

    gear_ratios: tuple[float, ...] = _positive()
    final_drive_ratio: float = _positive()
    gearbox_efficiency: float = _fraction()
    final_drive_efficiency: float = _fraction()
    gearbox_output_inertia_kg_m2: float = _positive()
    carrier_inertia_kg_m2: float = _positive()

    def _check(self, path: str) -> None:
        g = self.gear_ratios
        if len(g) < 1:
            raise TwinInputError(f"{path}.gear_ratios must list at least one gear")
        if any(b >= a for a, b in zip(g, g[1:])):
            raise TwinInputError(
                f"{path}.gear_ratios must be strictly decreasing (1st gear first), got {list(g)}")


@dataclass(frozen=True, slots=True)
class MotorLossModel:
    """Coefficients of the induction motor + inverter loss model (`twin.physics.motor.induction_loss_w`).

    Currents are per-phase RMS values, resistances per phase (star equivalent); "rated flux" is the
    flux below base speed. Calibration and the resulting efficiencies: models/van/MOTOR.md.

    Attributes:
        pole_pairs: p, pole pairs (2 for a four-pole machine).
        n_phases: m, number of phases.
        base_speed_rad_s: w_base, shaft speed where field weakening starts [rad/s].
        torque_constant_nm_per_a: k_t, shaft torque per RMS ampere of q-axis current at rated flux.
        magnetising_current_a: I_m, d-axis RMS current at rated flux [A].
        stator_resistance_ohm: R_s, warm, with cables and switch on-resistance [ohm].
        rotor_resistance_ohm: R_r, warm, referred to the stator [ohm].
        inverter_threshold_v: V_0, current-independent inverter drop (knee voltage + switching) [V].
        hysteresis_w_per_hz: k_h, hysteresis iron loss per Hz of electrical frequency at rated flux.
        eddy_w_per_hz2: k_e, eddy-current iron loss per Hz^2 at rated flux.
        friction_w_per_rad_s: c_f, bearing friction loss per rad/s.
        windage_w_s2_per_rad2: c_w, windage loss per (rad/s)^2.
        fixed_loss_w: P_0, controls, gate drives, sensors and contactor while the drive is enabled [W].
    """

    pole_pairs: int = _rng(1)
    n_phases: int = _rng(1)
    base_speed_rad_s: float = _positive()
    torque_constant_nm_per_a: float = _positive()
    magnetising_current_a: float = _rng(0.0)
    stator_resistance_ohm: float = _rng(0.0)
    rotor_resistance_ohm: float = _rng(0.0)
    inverter_threshold_v: float = _rng(0.0)
    hysteresis_w_per_hz: float = _rng(0.0)
    eddy_w_per_hz2: float = _rng(0.0)
    friction_w_per_rad_s: float = _rng(0.0)
    windage_w_s2_per_rad2: float = _rng(0.0)
    fixed_loss_w: float = _rng(0.0)


@dataclass(frozen=True, slots=True)
class MotorMapGrid:
    """Grid of the loss map made from the loss model: speeds 0..max, torques -max..+max, evenly spaced."""

    speed_max_rad_s: float = _positive()
    speed_points: int = _rng(2)
    torque_max_nm: float = _positive()
    torque_points: int = _rng(2)


LOSS_SOURCES = ("map", "model")


@dataclass(frozen=True, slots=True)
class Motor:
    """Traction motor envelope and loss data.

    `loss_source` picks where the drive loss comes from: "map" reads `map_file` (the shipped map,
    generated from `loss_model` on `map_grid` by models/van/make_motor_map.py); "model" evaluates
    `loss_model` on `map_grid` in memory, so that `--set motor.loss_model.*` takes effect.
    """

    rated_power_w: float = _positive()
    rated_speed_rad_s: float = _positive()
    peak_power_w: float = _positive()
    peak_torque_nm: float = _positive()
    max_speed_rad_s: float = _positive()
    regen_peak_torque_nm: float = _rng(0.0)
    regen_peak_power_w: float = _rng(0.0)
    speed_limit_taper_fraction: float = _rng(0.0, 0.5, lo_open=True)
    loss_source: str
    map_file: str
    map_grid: MotorMapGrid
    loss_model: MotorLossModel

    def _check(self, path: str) -> None:
        if self.rated_power_w > self.peak_power_w:
            raise TwinInputError(f"{path}.rated_power_w ({self.rated_power_w}) exceeds "
                                 f"{path}.peak_power_w ({self.peak_power_w})")
        if self.loss_source not in LOSS_SOURCES:
            raise TwinInputError(f"{path}.loss_source must be one of {', '.join(LOSS_SOURCES)}, "
                                 f"got {self.loss_source!r}")
        if not self.map_file:
            raise TwinInputError(f"{path}.map_file must name the motor loss map CSV")
        if self.loss_source == "model":
            g = self.map_grid
            if g.speed_max_rad_s < self.max_speed_rad_s:
                raise TwinInputError(f"{path}.map_grid.speed_max_rad_s ({g.speed_max_rad_s:g}) must reach "
                                     f"{path}.max_speed_rad_s ({self.max_speed_rad_s:g})")
            t_max = max(self.peak_torque_nm, self.regen_peak_torque_nm)
            if g.torque_max_nm < t_max:
                raise TwinInputError(f"{path}.map_grid.torque_max_nm ({g.torque_max_nm:g}) must reach the "
                                     f"peak torque ({t_max:g} N m)")


@dataclass(frozen=True, slots=True)
class Battery:
    """Tremblay-Dessaint pack data (datasheet points) and operating limits."""

    nominal_voltage_v: float = _positive()
    max_capacity_ah: float = _positive()
    internal_resistance_ohm: float = _positive()
    nominal_current_a: float = _positive()
    exponential_voltage_v: float = _positive()
    exponential_capacity_ah: float = _positive()
    full_voltage_v: float = _positive()
    nominal_capacity_ah: float = _positive()
    response_time_s: float = _positive()
    rated_energy_kwh: float = _positive()
    soc_initial: float = _rng(0.0, 1.0)
    soc_max: float = _rng(0.0, 1.0)
    soc_min: float = _rng(0.0, 1.0)
    min_voltage_v: float = _rng(0.0)
    max_voltage_v: float = _positive()
    max_discharge_current_a: float = _positive()
    max_charge_current_a: float = _positive()

    def _check(self, path: str) -> None:
        if not self.full_voltage_v > self.exponential_voltage_v > self.nominal_voltage_v:
            raise TwinInputError(
                f"{path}: need full_voltage_v > exponential_voltage_v > nominal_voltage_v, got "
                f"{self.full_voltage_v} / {self.exponential_voltage_v} / {self.nominal_voltage_v}")
        if not self.exponential_capacity_ah < self.nominal_capacity_ah < self.max_capacity_ah:
            raise TwinInputError(
                f"{path}: need exponential_capacity_ah < nominal_capacity_ah < max_capacity_ah, got "
                f"{self.exponential_capacity_ah} / {self.nominal_capacity_ah} / {self.max_capacity_ah}")
        if not self.soc_min < self.soc_max:
            raise TwinInputError(f"{path}.soc_min must be below {path}.soc_max")
        if not self.soc_min <= self.soc_initial <= self.soc_max:
            raise TwinInputError(f"{path}.soc_initial must lie in [soc_min, soc_max]")
        if not self.min_voltage_v < self.max_voltage_v:
            raise TwinInputError(f"{path}.min_voltage_v must be below {path}.max_voltage_v")


@dataclass(frozen=True, slots=True)
class Braking:
    """Blend of regenerative and friction braking."""

    regen_share: float = _rng(0.0, 1.0)
    regen_fade_start_kph: float = _rng(0.0)
    regen_fade_end_kph: float = _rng(0.0)
    friction_max_decel_mps2: float = _positive()

    def _check(self, path: str) -> None:
        if self.regen_fade_end_kph > self.regen_fade_start_kph:
            raise TwinInputError(f"{path}.regen_fade_end_kph must not exceed {path}.regen_fade_start_kph")


@dataclass(frozen=True, slots=True)
class Gears:
    """Gear strategy and its settings."""

    strategy: str
    upshift_kph: tuple[float, ...] = _positive()
    downshift_kph: tuple[float, ...] = _positive()
    shift_time_s: float = _rng(0.0, 5.0)
    min_dwell_s: float = _rng(0.0)
    optimal_margin_w: float = _rng(0.0)
    standstill_kph: float = _rng(0.0)
    neutral_spin_down_s: float = _positive()

    def _check(self, path: str) -> None:
        if self.upshift_kph and not self.standstill_kph < self.upshift_kph[0]:
            raise TwinInputError(f"{path}.standstill_kph ({self.standstill_kph:g}) must be below "
                                 f"{path}.upshift_kph[0] ({self.upshift_kph[0]:g})")


@dataclass(frozen=True, slots=True)
class Driver:
    """PI driver of the forward model."""

    kp_n_per_mps: float = _rng(0.0)
    ki_n_per_m: float = _rng(0.0)
    lookahead_s: float = _rng(0.0, 5.0)
    feedforward: bool
    integrator_limit_n: float = _rng(0.0)


@dataclass(frozen=True, slots=True)
class Simulation:
    """Forward-model time steps."""

    timestep_s: float = _rng(0.0, 0.05, lo_open=True)
    control_dt_s: float = _rng(0.0, 1.0, lo_open=True)
    standstill_mps: float = _rng(0.0, 1.0, lo_open=True)

    def _check(self, path: str) -> None:
        n = self.control_dt_s / self.timestep_s
        if abs(n - round(n)) > 1e-6 or round(n) < 1:
            raise TwinInputError(f"{path}.control_dt_s ({self.control_dt_s}) must be a whole multiple "
                                 f"of {path}.timestep_s ({self.timestep_s})")


@dataclass(frozen=True, slots=True)
class Stated:
    """Where the figures the study states about the van live (read by `load_study_figures`)."""

    figures_file: str

    def _check(self, path: str) -> None:
        if not self.figures_file:
            raise TwinInputError(f"{path}.figures_file must name the study-figures YAML file")


@dataclass(frozen=True, slots=True)
class StudyFigures:
    """The study's published figures (models/van/study_figures.yaml, each with its source in the paper).

    Nothing in the models reads them: `twin check`, `twin topspeed`, `twin steady` and `twin report` set
    the twin's results beside them. Per-cycle figures are keyed by cycle name, per-axle ones by final ratio.
    """

    final_ratios: tuple[float, ...] = _positive()
    max_torque_nm: float = _positive()
    max_speed_kph: float = _positive()
    top_speed_kph_by_final_ratio: dict[float, float] = _positive()
    motor_voltage_range_v: tuple[float, ...] = _positive()
    soc_end_pct: dict[str, float] = _rng(0.0, 100.0)
    saving_wh: dict[str, float]
    saving_pct: dict[str, float]
    saving_range_pct: tuple[float, ...]
    model_vs_test_pct: dict[float, dict[str, float]]
    efficiency_peak_pct_at_kph: dict[float, float] = _rng(0.0, 100.0)
    efficiency_at_least_pct_above_kph: dict[float, float] = _rng(0.0, 100.0)
    efficiency_at_most_pct_below_kph: dict[float, float] = _rng(0.0, 100.0)
    wltc3_distance_km: float = _positive()
    wltc3_max_speed_kph: float = _positive()
    gears_by_speed_kph: dict[float, tuple[int, ...]] = _rng(1)
    grade_profiles_per_ratio: int = _rng(1)

    def _check(self, path: str) -> None:
        if len(self.final_ratios) != 2 or self.final_ratios[0] == self.final_ratios[1]:
            raise TwinInputError(f"{path}final_ratios.value must be two different final ratios [original, new], "
                                 f"got {list(self.final_ratios)}")
        for key in ("motor_voltage_range_v", "saving_range_pct"):
            lo_hi = getattr(self, key)
            if len(lo_hi) != 2 or not lo_hi[0] < lo_hi[1]:
                raise TwinInputError(f"{path}{key}.value must be [low, high] with low < high, got {list(lo_hi)}")


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """All parameters of one van. `base_dir` (not a YAML key) resolves relative file names."""

    schema_version: int
    name: str
    environment: Environment
    vehicle: Vehicle
    road_load: RoadLoad
    driveline: Driveline
    motor: Motor
    battery: Battery
    braking: Braking
    gears: Gears
    driver: Driver
    simulation: Simulation
    stated: Stated
    base_dir: str = field(default=".", metadata={"internal": True})

    def _check(self, path: str) -> None:
        if self.schema_version != SCHEMA_VERSION:
            raise TwinInputError(f"schema_version must be {SCHEMA_VERSION}, got {self.schema_version}")
        n = len(self.driveline.gear_ratios)
        for key in ("upshift_kph", "downshift_kph"):
            if len(getattr(self.gears, key)) != n - 1:
                raise TwinInputError(f"gears.{key} must list {n - 1} speeds (one per shift of the "
                                     f"{n}-speed gearbox), got {len(getattr(self.gears, key))}")

    @property
    def study_figures_path(self) -> Path:
        """The study-figures file, resolved relative to the parameter file."""
        return (Path(self.base_dir) / self.stated.figures_file).resolve()

    @property
    def motor_map_path(self) -> Path:
        """The motor loss map file, resolved relative to the parameter file."""
        return (Path(self.base_dir) / self.motor.map_file).resolve()

    def replace(self, **changes: Any) -> VehicleParams:
        """A copy with whole sections replaced (`p.replace(driveline=...)`)."""
        return dataclasses.replace(self, **changes)

    def with_final_ratio(self, final_drive_ratio: float) -> VehicleParams:
        """A copy with another final-drive ratio (validated)."""
        return apply_overrides(self, [f"driveline.final_drive_ratio={float(final_drive_ratio)!r}"])


# ----------------------------------------------------------------------------------------------
# generic dict <-> dataclass machinery


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, path: str, meta: typing.Mapping[str, Any]) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _coerce(value, inner, path, meta)
    if dataclasses.is_dataclass(tp):
        return _from_dict(tp, value, path)
    if origin is dict:
        if not isinstance(value, dict):
            raise TwinInputError(f"{path} must be a mapping, got {type(value).__name__} {value!r}")
        return {_coerce(k, args[0], f"{path} (key {k!r})", {}): _coerce(v, args[1], f"{path}.{k}", meta)
                for k, v in value.items()}
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise TwinInputError(f"{path} must be a list, got {type(value).__name__} {value!r}")
        return tuple(_coerce(v, args[0], f"{path}[{i}]", meta) for i, v in enumerate(value))
    if tp is bool:
        if not isinstance(value, bool):
            raise TwinInputError(f"{path} must be true or false, got {value!r}")
        return value
    if tp in (float, int):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TwinInputError(f"{path} must be a number, got {type(value).__name__} {value!r}")
        if tp is int and not float(value).is_integer():
            raise TwinInputError(f"{path} must be a whole number, got {value!r}")
        if not math.isfinite(value):
            raise TwinInputError(f"{path} must be a finite number, got {value!r}")
        _check_range(float(value), path, meta)
        return tp(value)
    if tp is str:
        if not isinstance(value, str):
            raise TwinInputError(f"{path} must be a text, got {type(value).__name__} {value!r}")
        return value
    raise TypeError(f"unsupported field type {tp!r} at {path}")  # programming error, not user input


def _check_range(x: float, path: str, meta: typing.Mapping[str, Any]) -> None:
    lo, hi = meta.get("lo"), meta.get("hi")
    bad = (lo is not None and (x < lo or (meta.get("lo_open") and x == lo))) or (
        hi is not None and (x > hi or (meta.get("hi_open") and x == hi)))
    if bad:
        if hi is None:
            span = f"> {lo:g}" if meta.get("lo_open") else f">= {lo:g}"
        else:
            left = "(" if meta.get("lo_open") else "["
            right = ")" if meta.get("hi_open") else "]"
            span = f"in {left}{lo:g}, {hi:g}{right}"
        raise TwinInputError(f"{path} must be {span}, got {x!r}")


def _from_dict(cls: type, data: Any, path: str) -> Any:
    where = path or "the parameter file"
    if not isinstance(data, dict):
        raise TwinInputError(f"{where} must be a mapping of keys, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = [f for f in dataclasses.fields(cls) if not f.metadata.get("internal")]
    names = {f.name for f in fields}
    unknown = sorted(set(data) - names)
    if unknown:
        key = f"{path}.{unknown[0]}" if path else str(unknown[0])
        raise TwinInputError(f"unknown key '{key}' (valid keys here: {', '.join(sorted(names))})")
    kwargs = {}
    for f in fields:
        sub = f"{path}.{f.name}" if path else f.name
        if f.name not in data:
            raise TwinInputError(f"missing key '{sub}'")
        kwargs[f.name] = _coerce(data[f.name], hints[f.name], sub, f.metadata)
    obj = cls(**kwargs)
    check = getattr(obj, "_check", None)
    if check is not None:
        check(path)
    return obj


def to_dict(obj: Any) -> Any:
    """The YAML-ready mapping of a parameter dataclass (the inverse of the loader)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if not f.metadata.get("internal")}
    if isinstance(obj, tuple):
        return [to_dict(v) for v in obj]
    return obj


# ----------------------------------------------------------------------------------------------
# files and overrides


def default_params_path() -> Path:
    """The shipped `models/van/params.yaml` (the checkout's, or the installed package's data)."""
    from twin.resources import params_path

    return params_path()


MAX_PARAMS_FILE_BYTES = 1_000_000
"""A parameter file is a few kB; anything larger than this is refused before it is parsed."""

MAX_INT_DIGITS = 18
"""Integers with more digits than this (beyond any physical quantity, and past float precision) are refused."""

_FLOAT_E = r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"


class _ParamsLoader(yaml.SafeLoader):
    """YAML for parameter files: safe types only, no anchors or aliases (no "billion laughs"), string keys,
    no duplicate keys, integers of at most `MAX_INT_DIGITS` digits, and `1e3` / `1e-05` read as numbers
    (YAML 1.1 wants `1.0e+3`; Python writes `1e-05`, so a ratio passed through `--fr` stays a number)."""

    def compose_node(self, parent, index):  # noqa: ANN001, ANN201, D102
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise TwinInputError(f"{self._what}: aliases (*name) are not allowed in the twin's YAML files "
                                 f"(line {mark.line + 1})")
        event = self.peek_event()
        if getattr(event, "anchor", None):
            raise TwinInputError(f"{self._what}: anchors (&name) are not allowed in the twin's YAML files "
                                 f"(line {event.start_mark.line + 1})")
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):  # noqa: ANN001, ANN201, D102
        seen: dict[Any, Any] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            at = f"line {key_node.start_mark.line + 1}"
            number_ok = self._number_keys and isinstance(key, (int, float)) and not isinstance(key, bool)
            if not isinstance(key, str) and not number_ok:
                kind = "a name (text) or a number" if self._number_keys else "a name (text)"
                raise TwinInputError(f"{self._what}: key {key!r} at {at} must be {kind}, not "
                                     f"{type(key).__name__}")
            if key in seen:
                raise TwinInputError(f"{self._what}: key '{key}' is given twice (lines {seen[key]} and "
                                     f"{key_node.start_mark.line + 1})")
            seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)

    def construct_yaml_int(self, node):  # noqa: ANN001, ANN201, D102
        digits = sum(c.isdigit() for c in str(node.value))
        if digits > MAX_INT_DIGITS:
            raise TwinInputError(f"{self._what}: the integer at line {node.start_mark.line + 1} has {digits} digits "
                                 f"(at most {MAX_INT_DIGITS})")
        return super().construct_yaml_int(node)


_ParamsLoader.add_constructor("tag:yaml.org,2002:int", _ParamsLoader.construct_yaml_int)
_ParamsLoader.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(_FLOAT_E),
                                    list("-+0123456789."))


def _load_params_yaml(text: str, what: str, number_keys: bool = False) -> Any:
    loader = _ParamsLoader(text)
    loader._what = what
    loader._number_keys = number_keys
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def read_yaml(path: Path, what: str = "params file", number_keys: bool = False) -> Any:
    """Read a parameter YAML file; every failure becomes one TwinInputError line.

    Bounded on hostile input: files over `MAX_PARAMS_FILE_BYTES`, binary (NUL bytes) or non-UTF-8 files,
    anchors and aliases, non-text or duplicate keys and over-long integers are refused (`_ParamsLoader`);
    `number_keys` also admits numbers as keys (the study figures are keyed by final ratio).
    """
    where = f"{what} '{path}'"
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_PARAMS_FILE_BYTES + 1)
    except FileNotFoundError:
        raise TwinInputError(f"{what} '{path}' does not exist") from None
    except IsADirectoryError:
        raise TwinInputError(f"{what} '{path}' is a folder, not a file") from None
    except OSError as exc:
        raise TwinInputError(f"{what} '{path}' cannot be read: {exc.strerror}") from None
    if len(data) > MAX_PARAMS_FILE_BYTES:
        raise TwinInputError(f"{where} is larger than {MAX_PARAMS_FILE_BYTES // 1000} kB: not a parameter file")
    if b"\0" in data:
        raise TwinInputError(f"{where} is a binary file, not YAML text")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TwinInputError(f"{where} is not UTF-8 text (byte {exc.start})") from None
    try:
        return _load_params_yaml(text, where, number_keys)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise TwinInputError(f"{where}: malformed YAML{at}: {problem}") from None
    except RecursionError:
        raise TwinInputError(f"{where}: nested too deeply") from None


def _set_dotted(raw: dict, dotted: str, value: Any) -> None:
    keys = dotted.split(".")
    node: Any = raw
    for depth, key in enumerate(keys):
        here = ".".join(keys[: depth + 1])
        if not isinstance(node, dict) or key not in node:
            valid = ", ".join(sorted(node)) if isinstance(node, dict) else "(none: not a section)"
            raise TwinInputError(f"{param('overrides')}: unknown key '{here}' (valid keys here: {valid})")
        if depth == len(keys) - 1:
            if isinstance(node[key], dict):
                raise TwinInputError(f"{param('overrides')}: '{here}' is a section, name one of its keys")
            node[key] = value
        else:
            node = node[key]


def parse_override(text: str) -> tuple[str, Any]:
    """Split `dotted.key=value`; the value is read as YAML (numbers, lists, true/false, null)."""
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise TwinInputError(f"{param('overrides')} expects dotted.key=value, got {text!r}")
    try:  # the parameter files' loader: `1e3` is a number, aliases and huge integers are refused
        parsed = _load_params_yaml(value, f"{param('overrides')} {key}") if value.strip() else None
    except yaml.YAMLError:
        raise TwinInputError(f"{param('overrides')} {key}: cannot read value {value!r}") from None
    except RecursionError:
        raise TwinInputError(f"{param('overrides')} {key}: value nested too deeply") from None
    return key, parsed


def params_from_mapping(raw: Any, base_dir: str | Path = ".", overrides: typing.Iterable[str] = ()) -> VehicleParams:
    """Validate a raw mapping (with overrides applied) into VehicleParams."""
    if not isinstance(raw, dict):
        raise TwinInputError("the parameter file must hold a mapping of sections")
    raw = _deepcopy(raw)
    for text in overrides:
        key, value = parse_override(text)
        _set_dotted(raw, key, value)
    params = _from_dict(VehicleParams, raw, "")
    # physical floors that the dataclass ranges (> 0) cannot express: MuJoCo refuses bodies lighter than
    # its spinning parts with a message of its own, so a van of grams is named here, by its key
    if params.vehicle.mass_kg < MIN_VEHICLE_MASS_KG:
        raise TwinInputError(f"vehicle.mass_kg must be at least {MIN_VEHICLE_MASS_KG:g} kg (a vehicle), got "
                             f"{params.vehicle.mass_kg!r}")
    return dataclasses.replace(params, base_dir=str(base_dir))


MIN_VEHICLE_MASS_KG = 1.0
"""Lightest vehicle the parameter check accepts (the models' spinning parts weigh grams)."""


def _deepcopy(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _deepcopy(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_deepcopy(v) for v in x]
    return x


def load_vehicle(path: str | Path | None = None, overrides: typing.Iterable[str] = ()) -> VehicleParams:
    """Load, override and validate a parameter file.

    Args:
        path: the YAML file; None = `models/van/params.yaml` of the checkout.
        overrides: `dotted.key=value` strings applied before validation.

    Returns:
        The validated, immutable parameters.

    Raises:
        TwinInputError: a missing or malformed file, an unknown or missing key, a bad value.
    """
    p = Path(path) if path is not None else default_params_path()
    raw = read_yaml(p)
    return params_from_mapping(raw, base_dir=p.resolve().parent, overrides=list(overrides))


def apply_overrides(params: VehicleParams, overrides: typing.Iterable[str]) -> VehicleParams:
    """A validated copy of `params` with `dotted.key=value` overrides applied."""
    return params_from_mapping(to_dict(params), base_dir=params.base_dir, overrides=list(overrides))


def dump_params(params: VehicleParams) -> str:
    """The effective parameters as YAML text (written next to every run's results)."""
    return yaml.safe_dump(to_dict(params), sort_keys=False)


_FIGURES_CACHE: dict[tuple[str, float, int], StudyFigures] = {}


def load_study_figures(params: VehicleParams) -> StudyFigures:
    """Read and validate the study's figures named by `stated.figures_file` (cached by path and mtime).

    Every entry of the file is a mapping `{value: ..., source: "..."}`; the source (figure, table or
    section of the paper) is required, so no figure arrives without its provenance.

    Raises:
        TwinInputError: a missing or malformed file, an unknown or missing entry, a missing source, a bad value.
    """
    path = params.study_figures_path
    try:
        st = path.stat()
    except OSError:
        raise TwinInputError(f"study figures file '{path}' does not exist (stated.figures_file)") from None
    key = (str(path), st.st_mtime, st.st_size)
    hit = _FIGURES_CACHE.get(key)
    if hit is None:
        hit = study_figures_from_mapping(read_yaml(path, "study figures file", number_keys=True), str(path))
        _FIGURES_CACHE[key] = hit
    return hit


def study_figures_from_mapping(raw: Any, where: str = "study figures") -> StudyFigures:
    """Validate the raw mapping of a study-figures file (entries `{value, source}`) into StudyFigures."""
    if not isinstance(raw, dict):
        raise TwinInputError(f"{where}: must hold a mapping of figures")
    values = {}
    for name, entry in raw.items():
        if not isinstance(entry, dict) or set(entry) != {"value", "source"}:
            raise TwinInputError(f"{where}: entry '{name}' must be a mapping with exactly the keys value and source")
        if not isinstance(entry["source"], str) or not entry["source"].strip():
            raise TwinInputError(f"{where}: entry '{name}' needs a source (figure, table or section of the paper)")
        values[name] = entry["value"]
    try:
        return _from_dict(StudyFigures, values, "")
    except TwinInputError as exc:
        raise TwinInputError(f"{where}: {exc}") from None
