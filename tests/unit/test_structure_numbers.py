"""Structure: no vehicle number as a default or a module constant in `twin` or `controllers`.

Every coefficient of the van has its one home in models/van/params.yaml (issue 10), every standard value
one named constant (issue 19). Three walks, each against an allow-list it must equal exactly:

- dataclass (and NamedTuple) fields: every module of both packages is imported, and each field whose
  default (or default factory's value) is a number or holds numbers is collected (`ALLOWED`);
- keyword defaults of public functions and methods (an `ast` walk of the source; a default that is a
  number, holds numbers, or is arithmetic on number literals) (`ALLOWED_DEFAULTS`);
- module constants: a module-level name bound to such a literal (`ALLOWED_CONSTANTS`; a module that is the
  home of one kind of number, `twin.units` and `twin.limits`, is allowed whole in `HOME_MODULES`).

Each entry is a number that is not a vehicle number, with the reason (and, for a standard value, its
source). A new numeric default or constant fails the test (move it to params.yaml, name it once, or allow
it here with a reason); an entry whose number has gone fails too (delete it), so the lists cannot rot.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import numbers
import pkgutil
from pathlib import Path
from typing import Any

import controllers
import twin

#: (module, class, field) -> why this numeric default is not a vehicle number.
ALLOWED: dict[tuple[str, str, str], str] = {
    ("twin.physics.battery", "BatteryState", "i_filt_a"): "initial state: the filtered current starts at rest",
    ("twin.render.video", "VideoSettings", "width"): "video output setting (the CLI's --width), not the van",
    ("twin.render.video", "VideoSettings", "height"): "video output setting (the CLI's --height), not the van",
    ("twin.render.video", "VideoSettings", "fps"): "video output setting (the CLI's --fps), not the van",
    ("twin.render.video", "VideoSettings", "overlay"): "flag: draw the data panels",
}


def _modules() -> list[Any]:
    names = []
    for pkg in (twin, controllers):
        names.append(pkg.__name__)
        names += [m.name for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + ".")
                  if not m.name.endswith("__main__")]  # __main__ runs the CLI on import
    return [importlib.import_module(n) for n in sorted(names)]


def _holds_number(value: Any) -> bool:
    if isinstance(value, numbers.Number):
        return True
    if isinstance(value, (tuple, list, set, frozenset)):
        return any(_holds_number(v) for v in value)
    if isinstance(value, dict):
        return any(_holds_number(k) or _holds_number(v) for k, v in value.items())
    return False


def _field_defaults(cls: type) -> dict[str, Any]:
    if dataclasses.is_dataclass(cls):
        out = {}
        for f in dataclasses.fields(cls):
            if f.default is not dataclasses.MISSING:
                out[f.name] = f.default
            elif f.default_factory is not dataclasses.MISSING:
                out[f.name] = f.default_factory()
        return out
    if issubclass(cls, tuple) and hasattr(cls, "_fields"):  # NamedTuple
        return dict(getattr(cls, "_field_defaults", {}))
    return {}


def _numeric_defaults() -> dict[tuple[str, str, str], Any]:
    found = {}
    for mod in _modules():
        for cname, cls in vars(mod).items():
            if not inspect.isclass(cls) or cls.__module__ != mod.__name__:
                continue
            for fname, value in _field_defaults(cls).items():
                if _holds_number(value):
                    found[(mod.__name__, cname, fname)] = value
    return found


def test_the_walk_sees_the_packages_classes() -> None:
    # the walk reaches the parameter dataclasses (no defaults) and a class with an allowed default
    names = {(m.__name__, c) for m in _modules() for c in vars(m)}
    assert ("twin.config", "MotorLossModel") in names and ("controllers.pi_driver", "PIDriverGains") in names
    assert ("twin.physics.battery", "BatteryState", "i_filt_a") in _numeric_defaults()


def test_the_walk_catches_a_numeric_default() -> None:
    @dataclasses.dataclass
    class Probe:
        lookahead_s: float = 0.5
        ratios: tuple[float, ...] = (3.6, 1.9)
        name: str = "x"

    got = {k for k, v in _field_defaults(Probe).items() if _holds_number(v)}
    assert got == {"lookahead_s", "ratios"}


def test_no_vehicle_number_as_a_dataclass_default() -> None:
    found = _numeric_defaults()
    new = sorted(set(found) - set(ALLOWED))
    gone = sorted(set(ALLOWED) - set(found))
    assert not new, ("numeric defaults that look like vehicle numbers (move them to models/van/params.yaml, or "
                     "allow them in ALLOWED with a reason): "
                     + "; ".join(f"{m}.{c}.{f} = {found[(m, c, f)]!r}" for m, c, f in new))
    assert not gone, "ALLOWED entries without a numeric default any more (delete them): " + "; ".join(
        ".".join(k) for k in gone)
    assert all(reason.strip() for reason in ALLOWED.values())


# ------------------------------------------------------------------------------- function defaults, constants

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("twin", "controllers")

#: (module, function or Class.method, parameter) -> why this numeric keyword default is not a vehicle number.
ALLOWED_DEFAULTS: dict[tuple[str, str, str], str] = {
    ("twin.view", "open_view", "speed"): "play speed of the replay: real time",
    ("twin.view.panels", "efficiency_contours", "n_grid"): "drawing: grid points per axis of the efficiency contours",
    ("twin.view.server", "serve", "port"): "network: 0 = the first free port (the CLI's --port default)",
    ("twin.backward.battery_solver", "first_order_lag", "y0"): "initial state of the filter: at rest",
    ("twin.backward.battery_solver", "simulate_power_profile", "n_iter"): "solver passes (numerical choice, "
                                                                          "docs/PERFORMANCE.md)",
    ("twin.backward.battery_solver", "simulate_power_profile", "i_filt0_a"): "initial state: filtered current at rest",
    ("twin.executor", "make_executor", "timeout_s"): "Dask connection timeout (infrastructure, the CLI's "
                                                     "--dask-timeout default)",
    ("twin.forward.model", "coastdown", "v0_kph"): "GTR 15 Annex 4 coast-down: from 100 km/h ...",
    ("twin.forward.model", "coastdown", "v1_kph"): "... down to 20 km/h (the standard's speed range)",
    ("twin.forward.sim", "DynoSim.step", "nstep"): "one physics step per call",
    ("twin.gears.optimal", "optimal_gears", "hold_samples"): "off switch: no minimum hold",
    ("twin.gears.optimal", "optimal_gears", "margin_w"): "off switch: no shift margin",
    ("twin.gears.schedule", "schedule_gears_vectorised", "initial_gear"): "the van starts in 1st gear",
    ("twin.gears.schedule", "ScheduleShifter.reset", "gear"): "the van starts in 1st gear",
    ("twin.io", "to_json", "indent"): "JSON layout",
    ("twin.lab.calibration", "calibrate", "step_s"): "the backward model's native 1 s step",
    ("twin.lab.measured", "MeasuredRun.gear_table", "max_shift_s"): "a logged shift lasts at most 2 s (reading "
                                                                     "a gear column)",
    ("twin.lab.synthetic", "measured_frame", "rate_hz"): "synthetic measured runs: a 10 Hz logger",
    ("twin.lab.synthetic", "measured_frame", "seed"): "seed of the made-up noise",
    ("twin.lab.synthetic", "measured_frame", "current_offset_a"): "off switch: no sensor offset",
    ("twin.lab.synthetic", "coastdown_frame", "rate_hz"): "synthetic coast-downs: a 10 Hz logger",
    ("twin.lab.synthetic", "coastdown_frame", "noise_kmh"): "made-up speed noise of the synthetic logger",
    ("twin.lab.synthetic", "coastdown_frame", "seed"): "seed of the made-up noise",
    ("twin.lab.validation", "run_measured", "lookahead_s"): "a measured trace is driven as it was: no lookahead",
    ("twin.lab.validation", "validate_run", "step_s"): "the backward model's native 1 s step",
    ("twin.lab.validation", "validate_run", "lookahead_s"): "a measured trace is driven as it was: no lookahead",
    ("twin.physics.battery", "BatteryState.from_soc", "i_filt_a"): "initial state: the filtered current at rest",
    ("twin.physics.motor", "within_envelope", "tol_nm"): "exact comparison unless a tolerance is asked",
    ("twin.physics.vehicle", "tractive_force_n", "grade"): "on the level",
    ("twin.physics.vehicle", "tractive_force_n", "total_ratio"): "neutral (no rotating-inertia term)",
    ("twin.physics.vehicle", "gradability_rad", "accel_mps2"): "at constant speed",
    ("twin.physics.vehicle", "gradability_rad", "total_ratio"): "neutral (no rotating-inertia term)",
    ("twin.powertrain", "powertrain_point", "regen_allowed"): "share of regeneration allowed: all (a fraction)",
    ("twin.powertrain", "top_speed_mps", "v_max_mps"): "upper end of the top-speed search (288 km/h, above any "
                                                       "van)",
    ("twin.render.scene", "SceneRenderer.render", "t_video_s"): "the first frame",
    ("twin.studies", "new_figure", "nrows"): "figure layout",
    ("twin.studies", "new_figure", "ncols"): "figure layout",
    ("twin.studies", "new_figure", "width_in"): "figure layout",
    ("twin.studies", "new_figure", "height_in"): "figure layout",
    ("twin.studies.grades", "smooth_profiles", "net_climb"): "a profile that ends where it starts",
    ("twin.studies.range_test", "run_range", "max_repetitions"): "cut-off of the range loop (the pack stops the "
                                                                 "van long before)",
}

#: modules that are the home of one kind of number: every numeric constant there is allowed.
HOME_MODULES: dict[str, str] = {
    "twin.units": "the unit conversions, exact or by definition",
    "twin.limits": "the input limits of the twin (README, Limits)",
}

#: (module, constant) -> why this numeric module constant is not a vehicle number (a standard: its source).
ALLOWED_CONSTANTS: dict[tuple[str, str], str] = {
    ("twin.backward.battery_solver", "_LAG_LOG_SPAN"): "numerical: exponent span of the lag filter's scan",
    ("twin.backward.battery_solver", "_SEQUENTIAL_TRIGGER"): "numerical: when the solver falls back to the "
                                                             "sequential path",
    ("twin.backward.battery_solver", "_SEQUENTIAL_PREFIX_TOL"): "numerical tolerance",
    ("twin.backward.battery_solver", "_CHUNK_SAMPLES"): "numerical: block size (docs/PERFORMANCE.md)",
    ("twin.backward.model", "SWEEP_BLOCK_SAMPLES"): "numerical: block size of the sweep (docs/PERFORMANCE.md)",
    ("twin.backward.trace_repair", "TABLE_STEP_MPS"): "numerical: speed step of the catch-up table",
    ("twin.lab.checks", "BASE_SPEED_REL_TOL"): "how far the rounded base speed may be from the envelope corner",
    ("twin.config", "SCHEMA_VERSION"): "version of the parameter-file schema",
    ("twin.config", "MAX_PARAMS_FILE_BYTES"): "input limit of a parameter file",
    ("twin.config", "MAX_INT_DIGITS"): "input limit of an integer in a parameter file",
    ("twin.config", "MIN_VEHICLE_MASS_KG"): "input check: the lightest vehicle accepted",
    ("twin.cycles.traces", "_MAX_ABS_GRADE"): "input check: grade 1 (45 degrees) at most",
    ("twin.cycles.traces", "_GRADE_TOLERANCE"): "numerical tolerance",
    ("twin.cycles.traces", "_SPEED_COLUMNS"): "units of a cycle file's speed column (unit factors)",
    ("twin.export.pybamm", "SOLVER_RTOL"): "numerical: PyBaMM's solver tolerance (docs/PYBAMM.md)",
    ("twin.export.pybamm", "SOLVER_ATOL"): "numerical: PyBaMM's solver tolerance (docs/PYBAMM.md)",
    ("twin.export.pybamm", "_UNIFORM_REL"): "numerical tolerance: steps equal to 1e-9 are one step",
    ("twin.view.panels", "_EFFICIENCY_LEVELS"): "drawing: the efficiency contours drawn on the motor map",
    ("twin.view.panels", "_PLOT_POINTS"): "drawing: points per plotted line (a frame stays cheap)",
    ("twin.view.panels", "_WINDOW_S"): "drawing: cycle time shown around the cursor",
    ("twin.view.panels", "_TRAIL_S"): "drawing: cycle time of the operating point's trail",
    ("twin.view.replay", "PLAY_SPEEDS"): "user interface: the play speeds offered",
    ("twin.view.server", "FRAME_PERIOD_S"): "user interface: 60 frames per second",
    ("twin.view.server", "_START_TIMEOUT_S"): "infrastructure: how long the server may take to start",
    ("twin.render.frames", "MIN_PEAK_KBPS"): "video: the lowest peak bit rate (below it small clips turn to blocks)",
    ("twin.render.overlay", "SMALL_PX_720P"): "legibility: the overlay's small text height at 720p (the render test)",
    ("twin.render.overlay", "TEXT_PX_720P"): "legibility: the overlay's text height at 720p (the render test)",
    ("twin.studies.report", "FORWARD_PROFILES"): "run time: grade profiles the report's forward model drives",
    ("twin.cli.common", "HELP_WIDTH"): "layout: every --help example fits in 100 columns (issue 18)",
    ("twin.lab.calibration", "WORSE_SLACK_PCT"): "numerical: a change of the validation error under 0.005 points "
                                                 "is neither better nor worse",
    ("twin.lab.validation", "SAMPLE_LABELS"): "plot labels: a quantity's words, the unit shown and its factor",
    ("twin.forward.model", "COAST_MAX_S"): "cut-off of a coast-down that never ends",
    ("twin.forward.sim", "SPIN_BODY_MASS_KG"): "numerical: negligible mass of a spinning body (the joint "
                                               "armature carries J)",
    ("twin.forward.sim", "SPIN_BODY_INERTIA_KG_M2"): "numerical: negligible body inertia (idem)",
    ("twin.cycles.prescribed", "ECE_STARTS_S"): "UN R83 / NEDC: the four ECE-15 segments start every 195 s",
    ("twin.cycles.prescribed", "EUDC_START_S"): "UN R83 / NEDC: the EUDC starts at 780 s",
    ("twin.lab.calibration", "RESIDUAL_SCALES"): "scales of the fit's residuals (a numerical choice)",
    ("twin.lab.calibration", "UNIDENTIFIABLE_CORRELATION"): "when two fitted keys are called unidentifiable",
    ("twin.lab.calibration", "FORWARD_CHECK_TOLERANCE_PCT"): "agreement asked of the forward check",
    ("twin.lab.calibration", "DEFAULT_RELATIVE_BOUND"): "default bounds of a fitted key: start +/- 50 %",
    ("twin.lab.coastdown", "REFERENCE_SPEEDS_KPH"): "GTR 15 Annex 4 §4.3: the reference speeds",
    ("twin.lab.coastdown", "BAND_HALF_WIDTH_KPH"): "GTR 15 Annex 4 §4.3: the speed band is +/- 5 km/h",
    ("twin.lab.coastdown", "TOLERANCE_N"): "GTR 15 Annex 4: road-load tolerance of the dyno setting, 10 N",
    ("twin.lab.coastdown", "_H"): "GTR 15 Annex 4: statistical-accuracy factors h(n)",
    ("twin.lab.coastdown", "MAX_RISE_KPH"): "input check: a coast-down does not speed up",
    ("twin.lab.dyno_setting", "GTR_INITIAL_SETTING"): "GTR 15 Annex 4 §8.1: the initial setting's fractions",
    ("twin.lab.dyno_setting", "COAST_FROM_KPH"): "GTR 15 Annex 4: coast-downs start above the highest "
                                                 "reference speed",
    ("twin.lab.dyno_setting", "COAST_TO_KPH"): "GTR 15 Annex 4: ... and end below the lowest",
    ("twin.lab.dyno_setting", "MAX_ITERATIONS"): "cut-off of the setting iteration",
    ("twin.lab.measured", "MIN_DURATION_S"): "input check: a measured run lasts at least 10 s",
    ("twin.lab.measured", "MAX_DROPOUT_S"): "input check: longest gap of a channel",
    ("twin.lab.measured", "MAX_DROPOUT_FRACTION"): "input check: share of a channel that may be missing",
    ("twin.lab.measured", "STANDSTILL_NOISE_KPH"): "measured speed below this reads as standstill (sensor noise)",
    ("twin.lab.measured", "POWER_AGREEMENT"): "input check: logged power against V i",
    ("twin.lab.measured", "RATE_AGREEMENT"): "input check: the sidecar's rate against the time stamps",
    ("twin.lab.measured", "_QUANTITIES"): "units of the measured columns (unit factors)",
    ("twin.lab.metrics", "J2951_DT_S"): "SAE J2951: 0.1 s integration step",
    ("twin.lab.metrics", "J2951_ZERO_SPEED_MPS"): "SAE J2951: speeds below this are zero",
    ("twin.lab.metrics", "J2951_MASS_FACTOR"): "SAE J2951: M_e = 1.015 ETW",
    ("twin.lab.metrics", "GTR15_IWR_LOW_PCT"): "GTR 15 Annex 6: IWR above -2 % ...",
    ("twin.lab.metrics", "GTR15_IWR_HIGH_PCT"): "GTR 15 Annex 6: ... and below +4 %",
    ("twin.lab.metrics", "GTR15_RMSSE_LIMITS_KMH"): "GTR 15 Annex 6: RMSSE limits",
    ("twin.lab.metrics", "TOLERANCE_BAND_KMH"): "GTR 15 Annex 6 §1.2.6.6: the +/- 2 km/h band",
    ("twin.lab.metrics", "TOLERANCE_WINDOW_S"): "GTR 15 Annex 6 §1.2.6.6: within +/- 1 s",
    ("twin.lab.metrics", "TOLERANCE_MAX_EVENT_S"): "GTR 15 Annex 6 §1.2.6.6: excursions up to 1 s",
    ("twin.lab.metrics", "TOLERANCE_MAX_EVENTS"): "GTR 15 Annex 6 §1.2.6.6: at most 10 excursions",
    ("twin.lab.metrics", "TOLERANCE_GRID_HZ"): "numerical: grid of the band check",
    ("twin.lab.synthetic", "DEFAULT_NOISE"): "made-up sensor noise of the synthetic logger",
    ("twin.lab.targets", "NOT_EVALUABLE_SIGMA"): "residual of a target the twin cannot evaluate",
    ("twin.lab.targets", "MET_SIGMAS"): "a target is met within 1 or 2 sigma",
    ("twin.lab.targets", "MAX_TARGETS"): "input limit of a targets file",
    ("twin.lab.measured", "WHEEL_FORCE_MIN_SPEED_MPS"): "force from power is undefined at rest",
    ("twin.lab.validation", "DEFAULT_SMOOTH_S"): "smoothing of the measured speed per model (numerical choice)",
    ("twin.lab.wltc", "PMR_CLASS_LIMITS_W_PER_KG"): "GTR 15 Annex 1 §2: class limits 22 and 34 W/kg",
    ("twin.lab.wltc", "CLASS3B_MIN_VMAX_KPH"): "GTR 15 Annex 1 §3.3: class 3b from v_max 120 km/h",
    ("twin.lab.wltc", "KR_INERTIA"): "GTR 15 Annex 1 §8.3: 1.03 TM (rotating inertia)",
    ("twin.lab.wltc", "F_DSC_DECIMALS"): "GTR 15 Annex 1 §8.3: f_dsc rounded to 3 decimals",
    ("twin.lab.wltc", "F_DSC_MIN_APPLIED"): "GTR 15 Annex 1 §8.3: f_dsc applied above 0.010",
    ("twin.lab.wltc", "V_DSC_DECIMALS"): "GTR 15 Annex 1 §8.2: downscaled speeds to 1 decimal",
    ("twin.lab.wltc", "WLTC_CYCLES"): "GTR 15 Annex 1: the class of each WLTC",
    ("twin.lab.wltc", "DOWNSCALE"): "GTR 15 Annex 1 §8: the downscaling sections and parameters per class",
    ("twin.physics.battery", "CHARGE_SHIFT_FRACTION"): "Tremblay model: the charge branch's shift (0.1 Q)",
    ("twin.physics.battery", "_CHARGE_DENOMINATOR_FLOOR_FRACTION"): "numerical guard",
    ("twin.physics.battery", "_EMPTY_GUARD_FRACTION"): "numerical guard",
    ("twin.physics.battery", "_DENOMINATOR_FLOOR_V"): "numerical guard",
    ("twin.physics.motor", "_RECTIFIED_MEAN_PER_RMS"): "mathematics: 2 sqrt(2) / pi",
    ("twin.powertrain", "SHORTFALL_TOL_NM"): "numerical tolerance",
    ("twin.render.encoder", "_ENCODE_NS_PER_PX"): "measured encoder cost per preset (the time estimate)",
    ("twin.render.frames", "DEFAULT_SIZE"): "video output setting",
    ("twin.render.frames", "DEFAULT_FPS"): "video output setting",
    ("twin.render.frames", "MAX_AUTO_VIDEO_S"): "video output setting",
    ("twin.render.frames", "ORBIT_PERIOD_S"): "video camera setting",
    ("twin.render.frames", "QUALITY_PRESETS"): "video encoder presets (draft, final)",
    ("twin.render.frames", "_NICE_SPEEDUPS"): "video: the speed-ups chosen from",
    ("twin.render.frames", "_N_BUFFERS"): "video pipeline buffers",
    ("twin.render.frames", "_SWITCH_INTERVAL_S"): "video pipeline: thread switch interval",
    ("twin.render.overlay", "MIN_OVERLAY_SIZE"): "drawing",
    ("twin.render.overlay", "SPEED_PAST_S"): "drawing",
    ("twin.render.overlay", "SPEED_FUTURE_S"): "drawing",
    ("twin.render.overlay", "TIME_LABEL_EVERY_S"): "drawing",
    ("twin.render.overlay", "TRAIL_FRAMES"): "drawing",
    ("twin.render.overlay", "_OUTSIDE_TOL_KMH"): "drawing: solver noise at standstill is no excursion",
    ("twin.render.overlay", "DV_RANGE_KMH"): "drawing",
    ("twin.render.overlay", "_CHUNK_PX"): "drawing",
    ("twin.render.overlay", "_DPI"): "drawing",
    ("twin.render.overlay", "_PT_PER_PX"): "drawing",
    ("twin.render.overlay", "_PANEL_RGB"): "drawing: colour",
    ("twin.render.overlay", "_PANEL_ALPHA"): "drawing: colour",
    ("twin.render.overlay", "_TEXT"): "drawing: colour",
    ("twin.render.overlay", "_DIM"): "drawing: colour",
    ("twin.render.overlay", "_ACTUAL"): "drawing: colour",
    ("twin.render.overlay", "_OUTSIDE"): "drawing: colour",
    ("twin.render.overlay", "_REFERENCE"): "drawing: colour",
    ("twin.render.overlay", "_BAND"): "drawing: colour",
    ("twin.render.overlay", "_CURSOR"): "drawing: colour",
    ("twin.render.overlay", "_GOOD"): "drawing: colour",
    ("twin.render.overlay", "_REGEN"): "drawing: colour",
    ("twin.render.overlay", "_DRIVE"): "drawing: colour",
    ("twin.results", "FOLLOW_TOL_KMH"): "a trace is followed within 0.5 km/h (the summary's 'cannot follow')",
    ("twin.results", "AUDIT_LIMIT_PCT"): "energy-audit warning limits per model",
    ("twin.results", "AUDIT_ERROR_PCT"): "energy audit that is no result",
    ("twin.results", "PACK_SOC_TOL"): "numerical tolerance",
    ("twin.runs", "STEADY_DURATION_S"): "the study's constant-speed runs last one minute (Sec. 7.5)",
    ("twin.runs", "_START_TOL_S"): "numerical tolerance",
    ("twin.studies", "_RATIO_DECIMALS"): "ratio lists are rounded to 12 decimals",
    ("twin.studies.grades", "MAX_ANGLE_RAD"): "input check: grade 1 (45 degrees) at most",
    ("twin.studies.grades", "SMOOTH_MAX_GRADE"): "smooth generator: grade clipped to +/- 25 %",
    ("twin.studies.grades", "SMOOTH_MODES"): "smooth generator: cosines per profile",
    ("twin.studies.grades", "SMOOTH_RMS_GRADE"): "smooth generator's default RMS grade (the twin's choice)",
    ("twin.studies.grades", "SMOOTH_CORR_LENGTH_M"): "smooth generator's default correlation length (idem)",
    ("twin.studies.grades", "SEED"): "default seed of a profile set",
    ("twin.studies.sweep", "CLOSEST_DISTANCE_TOL_M"): "which ratios drive the cycle as far as the best one",
    ("twin.studies.topspeed", "SPEED_STEP_KMH"): "numerical: speed step of the search",
    ("twin.studies.topspeed", "UNREACHABLE_KMH"): "numerical: top of the search",
    ("twin.studies.topspeed", "FORWARD_RUN_S"): "length of the forward full-accelerator run",
    ("twin.studies.topspeed", "SETTLED_KMH"): "numerical: when the forward run has settled",
}


def _is_number_literal(node: ast.AST) -> bool:
    """A number, a container holding one, or arithmetic on number literals (`1.0 / 3.6`, `16 * 1800`)."""
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        return _is_number_literal(node.operand)
    if isinstance(node, ast.Constant):
        return isinstance(node.value, (int, float, complex)) and not isinstance(node.value, bool)
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return any(_is_number_literal(e) for e in node.elts)
    if isinstance(node, ast.Dict):
        return any(_is_number_literal(e) for e in [*node.keys, *node.values] if e is not None)
    if isinstance(node, ast.BinOp):
        return _is_number_literal(node.left) or _is_number_literal(node.right)
    if isinstance(node, ast.Call):  # DownscaleSpec(1, 651, ...), dict(a=1.0)
        return any(_is_number_literal(a) for a in [*node.args, *(k.value for k in node.keywords)])
    return False


def numeric_defaults(module: str, source: str) -> set[tuple[str, str, str]]:
    """(module, function, parameter) of every numeric keyword default of a public function or method."""
    found: set[tuple[str, str, str]] = set()

    def visit(body: list[ast.stmt], prefix: str) -> None:
        for node in body:
            if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                visit(node.body, f"{prefix}{node.name}.")
            elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not node.name.startswith("_"):
                a = node.args
                positional = [*a.posonlyargs, *a.args]
                pairs = [*zip(positional[len(positional) - len(a.defaults):], a.defaults),
                         *((k, d) for k, d in zip(a.kwonlyargs, a.kw_defaults) if d is not None)]
                found.update((module, prefix + node.name, arg.arg) for arg, d in pairs if _is_number_literal(d))

    visit(ast.parse(source).body, "")
    return found


def numeric_constants(module: str, source: str) -> set[tuple[str, str]]:
    """(module, name) of every module-level name bound to a number literal (see `_is_number_literal`)."""
    found = set()
    for node in ast.parse(source).body:
        if isinstance(node, ast.Assign):
            targets, value = node.targets, node.value
        elif isinstance(node, ast.AnnAssign) and node.value is not None:
            targets, value = [node.target], node.value
        else:
            continue
        if _is_number_literal(value):
            found.update((module, t.id) for t in targets if isinstance(t, ast.Name))
    return found


def _sources() -> dict[str, str]:
    out = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f.read_text(encoding="utf-8")
    return out


def test_the_source_walks_catch_numbers() -> None:
    src = ("X = 2.0\n_Y: float = -1e-3\nZ = 1.0 / 3.6\nNAME = 'a'\nT = (0.5, 'b')\nG = f(3)\nF = g(x)\n"
           "def f(a, b=0.5, *, c=(1, 2), d=None, e='x'):\n    k = 3.0\n"
           "def _private(z=1.0): pass\n"
           "class C:\n    def m(self, n=4): pass\n    def _h(self, n=4): pass\n")
    assert numeric_constants("m", src) == {("m", "X"), ("m", "_Y"), ("m", "Z"), ("m", "T"), ("m", "G")}
    assert numeric_defaults("m", src) == {("m", "f", "b"), ("m", "f", "c"), ("m", "C.m", "n")}


def test_no_unlisted_numeric_default_of_a_public_function() -> None:
    found = set().union(*(numeric_defaults(m, s) for m, s in _sources().items()))
    assert ("twin.io", "to_json", "indent") in found  # the walk sees the package
    new, gone = sorted(found - set(ALLOWED_DEFAULTS)), sorted(set(ALLOWED_DEFAULTS) - found)
    assert not new, ("numeric keyword defaults that may be vehicle or standard numbers (move them to params.yaml, "
                     "name them once, or allow them in ALLOWED_DEFAULTS with a reason): " + "; ".join(
                         f"{m}.{f}({p}=...)" for m, f, p in new))
    assert not gone, "ALLOWED_DEFAULTS entries without a numeric default any more (delete them): " + "; ".join(
        ".".join(k) for k in gone)
    assert all(reason.strip() for reason in ALLOWED_DEFAULTS.values())


def test_no_unlisted_numeric_module_constant() -> None:
    found = set().union(*(numeric_constants(m, s) for m, s in _sources().items()))
    assert ("twin.lab.metrics", "TOLERANCE_BAND_KMH") in found  # the walk sees the package
    assert {m for m, _ in found} >= set(HOME_MODULES), "a home module without constants: delete it from HOME_MODULES"
    found = {k for k in found if k[0] not in HOME_MODULES}
    new, gone = sorted(found - set(ALLOWED_CONSTANTS)), sorted(set(ALLOWED_CONSTANTS) - found)
    assert not new, ("numeric module constants that may be vehicle or standard numbers (move them to params.yaml, "
                     "or allow them in ALLOWED_CONSTANTS with a reason and source): " + "; ".join(
                         f"{m}.{c}" for m, c in new))
    assert not gone, "ALLOWED_CONSTANTS entries without a numeric constant any more (delete them): " + "; ".join(
        ".".join(k) for k in gone)
    assert all(reason.strip() for reason in [*ALLOWED_CONSTANTS.values(), *HOME_MODULES.values()])


def test_one_home_for_the_gtr15_band() -> None:
    """The tolerance band's 2 km/h and 1 s are written once (twin.lab.metrics); the overlay reads them."""
    from twin.lab import metrics
    from twin.render import overlay

    assert (overlay.BAND_KMH, overlay.BAND_WINDOW_S) == (metrics.TOLERANCE_BAND_KMH, metrics.TOLERANCE_WINDOW_S)
    sources = _sources()
    for m in ("twin.render.overlay", "twin.lab.metrics"):
        tree = ast.parse(sources[m])
        band_defaults = [d for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)
                         for a, d in zip(n.args.args[len(n.args.args) - len(n.args.defaults):], n.args.defaults)
                         if a.arg in ("band_kmh", "window_s") and isinstance(d, ast.Constant)]
        assert not band_defaults, f"{m}: a band default written as a number"
