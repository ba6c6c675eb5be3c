"""Controller parameters: one frozen value shared by every method and object.

`ControllerParams` nests one frozen dataclass per controller block (estimator, allocator,
tracker, closing, and the COP baseline's slip-driven grip). Every default lives here and only
here; the blocks take their parameters from these values. Field names are unique across the
blocks, so a change may name a field flat (`with_changes(beta1=0.1)`), as the console and
old presets do, or by block (`with_changes(allocator={"beta1": 0.1})`).

Presets are JSON or TOML files with one table per block. Old flat presets (one table of
fields, as written before the blocks) still load; `load` reports, in `PresetReport.notes`,
what it had to translate.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

from tacdexgrasp.hand.leap_hand import FULL_HAND_CURRENT, joint_torque_limit

SOLVERS = ("socp", "pyramid")
TRACKING = ("normal", "full")
PID_BASES = ("command", "measured")


MAX_PRESET_BYTES = 64 * 1024
"""Largest preset file read [bytes] (a full preset is about 2 kB)."""

GAMMA_UP_MAX = 3.5
"""[N] largest normal-force target accepted: the LEAP hand's XC330 servos at their highest
safe current (550 mA, 0.275 N*m) give 2.2-3.2 N at the fingertip in typical poses, so a larger
target cannot be realised and would only saturate the servos."""


def bounded(default, lo, hi, *, label: str = "", unit: str = "", step=None, slider=None):
    """A dataclass field with a default and its valid range [lo, hi] (checked on creation).

    The rest describes it to a front end (`control.param_fields`, the one place the
    console's sliders and the what-if boxes take their ranges from): label, a short name;
    unit, its SI unit ("" dimensionless); step, a sensible increment; slider, the span
    (within [lo, hi]) a slider shows, where the valid range is too wide to tune on one.
    """
    meta = {"range": (lo, hi), "label": label, "unit": unit}
    if step is not None:
        meta["step"] = step
    if slider is not None:
        meta["slider"] = tuple(slider)
    return field(default=default, metadata=meta)


def _check_numbers(obj, integers: tuple[str, ...] = ()) -> None:
    """Every numeric field a finite number within its range, `integers` whole numbers; booleans
    true or false and strings strings (a preset's "no" is no boolean)."""
    name = type(obj).__name__
    for f in fields(obj):
        value = getattr(obj, f.name)
        if f.type == "bool" and not isinstance(value, bool):
            raise ValueError(f"{name}.{f.name} must be true or false, got {value!r}")
        if f.type == "str" and not isinstance(value, str):
            raise ValueError(f"{name}.{f.name} must be a string, got {value!r}")
        if f.type in ("float", "int"):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{name}.{f.name} must be a number, got {value!r}")
            lo, hi = f.metadata.get("range", (0.0, math.inf))
            if not (math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"{name}.{f.name} must be in [{lo:g}, {hi:g}], got {value!r}")
    for f_name in integers:
        value = getattr(obj, f_name)
        if int(value) != value:
            raise ValueError(f"{name}.{f_name} must be a whole number, got {value!r}")


def _check_choice(obj, f_name: str, choices: tuple[str, ...]) -> None:
    value = getattr(obj, f_name)
    if value not in choices:
        raise ValueError(f"{type(obj).__name__}.{f_name} must be one of {choices}, got {value!r}")


@dataclass(frozen=True)
class EstimatorParams:
    """Tactile estimation of friction mu~ and weight support G~ (paper, Sec. III-C).

    mu_init: initial friction estimate and its floor (the paper's 0.4, "a reasonable lower
        bound"). mass_init [kg]: initial mass estimate and its floor (the paper's 20 g).
    mu_window, weight_window [ticks]: sliding-window lengths of the friction maximum and the
        weight mean.
    mu_smoothing [ticks]: consecutive friction observations averaged before the window
        maximum (1 = the paper's raw maximum).
    friction_threshold [N]: normal force above which a contact's |f_t| / f_n is used for mu
        (ratios at small forces are noise, and a window maximum of noise over-estimates mu).
    weight_threshold [N]: normal force above which a contact counts as loaded for G~.
    """

    mu_init: float = bounded(0.4, 0.05, 2.0, label="mu_init", step=0.01, slider=(0.05, 1.5))
    mass_init: float = bounded(
        0.020, 0.0, 2.0, label="G_init: mass_init", unit="kg", step=0.001, slider=(0.001, 0.3)
    )
    mu_window: int = bounded(300, 1, 3000, label="mu~ window", unit="ticks", slider=(1, 600))
    mu_smoothing: int = bounded(1, 1, 100)
    weight_window: int = bounded(10, 1, 300, label="G~ window", unit="ticks", slider=(1, 100))
    friction_threshold: float = bounded(0.3, 0.0, 2.0)
    weight_threshold: float = bounded(0.1, 0.0, 2.0)

    def __post_init__(self) -> None:
        _check_numbers(self, ("mu_window", "mu_smoothing", "weight_window"))


@dataclass(frozen=True)
class AllocatorParams:
    """Target forces from the estimates (the SOCP, its pyramid variant, the w/o SOCP split).

    beta1: weight of the smoothness term |f - f_prev|^2. beta2: weight of the force term
        |f|^2. gamma_up [N]: largest commanded normal force (the LEAP hand's limit).
    gamma_low [N]: static lower bound on every normal force.
    friction_margin: the cone and the tactile lower bound |f_t| / mu use friction_margin *
        mu~ (1 = the paper exactly). Without a margin a sliding contact shows |f_t| / f_n = mu,
        the window maximum gives mu~ = mu, and the lower bound then equals the present normal
        force: nothing raises the grip and the slide goes on.
    solver: "socp" (the exact cone, Clarabel) or "pyramid" (linearised cone, a QP).
    heuristic_eta: safety factor of the w/o SOCP ablation's split (the paper's 2).
    """

    beta1: float = bounded(0.05, 0.0, 10.0, label="beta1 (smoothness)", step=0.001, slider=(0, 1))
    beta2: float = bounded(
        0.01, 0.0, 10.0, label="beta2 (force penalty)", step=0.001, slider=(0, 0.2)
    )
    gamma_up: float = bounded(
        2.5, 0.05, GAMMA_UP_MAX, label="gamma_up", unit="N", step=0.05,
        slider=(0.5, GAMMA_UP_MAX),
    )
    gamma_low: float = bounded(0.0, 0.0, GAMMA_UP_MAX)
    friction_margin: float = bounded(0.9, 0.05, 1.0, label="friction margin", step=0.01)
    solver: str = "socp"
    heuristic_eta: float = bounded(2.0, 0.5, 5.0)

    def __post_init__(self) -> None:
        _check_numbers(self)
        _check_choice(self, "solver", SOLVERS)
        if self.gamma_low >= self.gamma_up:
            raise ValueError(f"gamma_low ({self.gamma_low}) must be below gamma_up")


@dataclass(frozen=True)
class TrackerParams:
    """Joint targets that realise the target forces (the force PID, or open loop).

    kp [rad/(N*m)], ki [rad/(N*m*s)], kd [rad*s/(N*m)]: force-PID gains on tau = J^T e.
    integral_limit [N*m*s]: clamp of each joint's integral of tau.
    max_step [rad]: largest joint-target change per tick.
    tracking: which part of each force error the PID drives to zero: "normal" (the paper's
        text: tangential forces arise passively, so an elongated object's contacts share the
        gravitational torque) or "full" (tau = J^T (f~ - f), the paper's equation; it pulls
        the tangential forces to the SOCP's torque-blind split and elongated objects turn).
    pid_abduction: let the PID move the fingers' abduction joints (False holds them at the
        grasp; the PID then acts in each finger's flexion plane).
    pid_base: "command" (q_cmd = q_cmd_prev + kp tau: the command keeps the servo deflection
        that carries the load) or "measured" (q_cmd = q + kp tau, the paper's form, which
        re-bases that deflection away every tick and creeps under a tangential load).
    servo_stiffness [N*m/rad]: the nominal joint stiffness the open-loop (w/o PID) tracker
        inverts, q = q_touch + K^-1 J^T f~ (the hand's datasheet model, never the true one).
    """

    kp: float = bounded(0.2, 0.0, 1.0, label="PID kp", unit="rad/(N*m)", step=0.01)
    ki: float = bounded(
        0.0, 0.0, 10.0, label="PID ki", unit="rad/(N*m*s)", step=0.01, slider=(0, 2)
    )
    kd: float = bounded(0.0, 0.0, 0.05, label="PID kd", unit="rad*s/(N*m)", step=0.001)
    integral_limit: float = bounded(0.1, 0.0001, 1.0)
    max_step: float = bounded(0.05, 0.0001, 0.2)
    tracking: str = "normal"
    pid_abduction: bool = False
    pid_base: str = "command"
    servo_stiffness: float = bounded(2.0, 0.1, 20.0)

    def __post_init__(self) -> None:
        _check_numbers(self)
        _check_choice(self, "tracking", TRACKING)
        _check_choice(self, "pid_base", PID_BASES)
        if not isinstance(self.pid_abduction, bool):
            raise ValueError(f"pid_abduction must be true or false, got {self.pid_abduction!r}")


@dataclass(frozen=True)
class ClosingParams:
    """The grasping stage.

    n1: closing steps (ticks) for the full planned delta dq_grasp.
    closing_overshoot: how far beyond the planned grasp (in units of dq_grasp) a finger keeps
        closing while it finds no contact.
    squeeze_eta: BODex's squeeze, q_pregrasp + eta dq_grasp (the paper's eta = 3).
    """

    n1: int = bounded(20, 1, 200)
    closing_overshoot: float = bounded(1.0, 0.0, 3.0)
    squeeze_eta: float = bounded(3.0, 0.0, 5.0)

    def __post_init__(self) -> None:
        _check_numbers(self, ("n1",))


@dataclass(frozen=True)
class SlipGripParams:
    """The COP baseline's grip (after Takahashi et al.; values chosen once for all objects).

    slip_step [m]: centre-of-pressure motion per frame taken as slip. squeeze [N]: grip
    increase per finger on slip. relax [N]: grip decrease per frame after `stable_time` [s]
    without slip. grip_min [N]: least grip per finger.
    """

    slip_step: float = bounded(0.0003, 1e-05, 0.01)
    squeeze: float = bounded(0.25, 0.0, GAMMA_UP_MAX)
    relax: float = bounded(0.02, 0.0, 1.0)
    stable_time: float = bounded(0.5, 0.0, 10.0)
    grip_min: float = bounded(0.3, 0.0, GAMMA_UP_MAX)

    def __post_init__(self) -> None:
        _check_numbers(self)


@dataclass(frozen=True)
class RobustParams:
    """The improved method's additions (read only by its blocks; see `robust_estimator`,
    `robust_allocation` and docs/controller.md "The improved method").

    mu_quantile: mu~ is this quantile of the window of smoothed friction observations instead
        of their maximum (a maximum of noisy ratios errs high; 1 = the maximum).
    mu_average [ticks]: friction observations averaged before the window quantile.
    mu_floor: the least mu~ once friction has been observed (mu_init is the first value).
    weight_rise_window [ticks]: m~ follows the mean of this many latest samples when it lies
        above the long-window mean (the weight arrives faster than a long mean can follow).
    settle_window [ticks], settle_tolerance: G~ counts as settled when the last
        `settle_window` mass samples stay within +-settle_tolerance (relative) of their mean.
    load_margin: the targets support (1 + load_margin) G~ (a margin for what G~ has not yet
        seen: lift acceleration, mass added between ticks).
    slip_ratio: a contact whose measured |f_t| / f_n reaches slip_ratio * (friction_margin *
        mu~), the cone the allocation plans with, is taken as slipping.
    slip_gain: a slipping contact's grip floor rises to (1 + slip_gain) times its measured
        normal force, each tick it slips.
    grip_relax [N per tick]: how fast a grip floor falls again while its contact sticks.
    gate_timeout [s]: longest the lift waits at its first centimetre for a settled grip.
    joint_torque_cap [N*m]: the servos' torque at their current limit, set by the Episode
        from the rig it drives (`hardware.Hand.torque_limit`; a value given here is replaced);
        the default is the full hand's 550 mA times the XC330's 0.517 N*m/A.
    cap_fraction: the share of each finger's tip force at that torque the allocation may ask
        for (the rest covers gear friction, about 0.02 N*m, and the servos' spread); see
        `robust_allocation`.
    moment_length [m]: > 0 adds the moment balance about the contacts' centroid to the
        allocation, torque residuals weighted as forces at this arm (`robust_allocation`);
        0 leaves it out. moment_window [ticks]: levers averaged for it.
    mass_memory: m~ stays at least mass_memory times the largest m~ since the grasp began
        (0 = no memory): a load that lifts off for a while (a push from below) does not
        leave the grip too weak for the weight's return.
    side_load_window [ticks]: > 0 adds to G~ the horizontal part of the measured net contact
        force, averaged over this many ticks: the grasp then also plans for a sideways load
        (a push, the carry's acceleration) it already supplies; 0 leaves it out.
    track_squeeze_only: the force PID drives only the squeeze part of the force errors, not
        their net force on the object (`force_pid` module doc): with pads that read a few
        percent off, the net part cannot be met and integrating it moves the grasp through
        the hand.
    mu_hold_settled: once G~ has settled (the weight is on the fingers), mu~ keeps the value
        it has: a contact that a later load (a push, a shake) drives past the estimate slides
        at the true mu, read a few percent high by the pads, and would otherwise widen the
        planned cones just when the grip should tighten.
    com_probe: probe the gentle first centimetre of an elongated object's lift for its centre
        of mass, and when it pivots about the pads, set it down and grasp it again over the
        estimate (`tacdexgrasp.episode.com_regrasp`; the Episode's stage, not a controller block).

    The slip and load reflex and the friction probe (`slip_reflex`; each switch off, with
    mu_safety 1, gives the method as it was before them):
    reflex: per-pad slip from the taxel field within one frame (`slip_detector`) tightens
        the grip: every contact's grip floor rises to its measured normal force plus
        reflex_gain times the weight estimate |G~| [N] (gross slip, a lost contact, a load's
        onset) or the slipping pad's alone (incipient slip). shear_jump [-], cop_step [m],
        motion_step [m]: the detector's thresholds.
    external_load: estimate the load beyond the weight (`external_load`), plan for it within
        the force caps, keep it out of G~. load_deadband: a residual beyond this share of
        m~ g is a load; load_absorb [ticks]: a load that lasts longer counts as weight.
    mu_safety: mu~ is this share of what the friction observations and the probe show (the
        pads read the ratio a few percent high: mu~ must err low).
    friction_probe: once the grip is settled and quiet for probe_wait [ticks], lower the
        squeeze until a contact cannot follow (`friction_probe`): mu_plan rises by
        probe_step every probe_step_ticks, up to probe_max_mu, never below probe_min_normal
        [N] at a loaded contact.
    friction_press [m]: before the lift, the wrist presses this far down on the object the
        table holds (the Episode's `press`, a method that `presses_friction`): the pads, held
        by their joints' targets, slide down its sides at their friction, and mu~ keeps the
        largest friction observation seen while the wrist went down before the weight was on
        the fingers (`robust_estimator`); 0: no press (the default: on, 1.5 mm, with
        inertia_window 15, it brings mu~ within 0.8-1.0 of the truth on 97 of 110 transport
        episodes against 49, the same transport success, but 158/180 of the robustness tests
        against 168; docs/reflex.md). The table carries the push, so the object cannot be
        dropped by it; the pads slide about 1 mm.
    plan_share: where the press raised mu~ above what the grasp's own observations show, the
        allocation plans with this share of mu~, never below those observations' value (the
        probe's mu_plan aside): mu~ is an estimate, to come near the truth from below; the
        margin the grip needs for the uneven share of the tangential load across its pads
        (only normal forces are tracked) is kept here, as an estimate erring low used to
        keep it. With the press's mu~ at 0.9-1.0 of the truth and all of it planned with, one
        pad of a grasp rides at its cone through the lift.
    inertia_window [ticks]: the support G~ also carries m~ times the largest wrist
        acceleration measured over this many ticks, less the load_margin g the plan's margin
        already covers, upward (the load a shake or a quick
        motion puts on the grasp, known from the arm before the pads feel it; the frame's lag
        makes the vector's direction a third of a period late at 3 Hz, so its size is taken,
        along the weight); 0: none (the default; measured with the press only).
    """

    mu_quantile: float = bounded(1.0, 0.5, 1.0)
    mu_average: int = bounded(5, 1, 100)
    mu_floor: float = bounded(0.4, 0.05, 2.0)
    weight_rise_window: int = bounded(3, 1, 100)
    settle_window: int = bounded(10, 2, 300)
    settle_tolerance: float = bounded(0.05, 0.001, 1.0)
    load_margin: float = bounded(0.2, 0.0, 2.0)
    slip_ratio: float = bounded(0.95, 0.5, 1.0)
    slip_gain: float = bounded(0.0, 0.0, 1.0)
    grip_relax: float = bounded(0.005, 0.0, 0.5)
    gate_timeout: float = bounded(3.0, 0.0, 10.0)
    joint_torque_cap: float = bounded(joint_torque_limit(FULL_HAND_CURRENT), 0.01, 2.0)
    cap_fraction: float = bounded(0.8, 0.1, 1.0)
    moment_length: float = bounded(0.0, 0.0, 1.0)
    moment_window: int = bounded(10, 1, 300)
    mass_memory: float = bounded(0.9, 0.0, 1.0)
    side_load_window: int = bounded(0, 0, 300)
    track_squeeze_only: bool = True
    mu_hold_settled: bool = False
    com_probe: bool = True
    reflex: bool = True
    shear_jump: float = bounded(0.3, 0.01, 10.0)
    cop_step: float = bounded(0.0005, 1e-05, 0.01)
    motion_step: float = bounded(0.001, 1e-05, 0.02)
    reflex_gain: float = bounded(0.3, 0.0, 3.0)
    external_load: bool = True
    load_deadband: float = bounded(0.25, 0.0, 5.0)
    load_absorb: int = bounded(90, 1, 3000)
    mu_safety: float = bounded(0.9, 0.5, 1.0)
    friction_probe: bool = False
    probe_wait: int = bounded(10, 1, 300)
    probe_step: float = bounded(0.05, 0.005, 0.5)
    probe_step_ticks: int = bounded(2, 1, 30)
    probe_max_mu: float = bounded(1.6, 0.1, 3.0)
    probe_min_normal: float = bounded(0.3, 0.0, GAMMA_UP_MAX)
    friction_press: float = bounded(0.0, 0.0, 0.005)
    plan_share: float = bounded(0.8, 0.3, 1.0)
    inertia_window: int = bounded(0, 0, 300)

    def __post_init__(self) -> None:
        _check_numbers(
            self,
            ("mu_average", "weight_rise_window", "settle_window", "moment_window",
             "side_load_window", "load_absorb", "probe_wait", "probe_step_ticks",
             "inertia_window"),
        )
        for name in ("track_squeeze_only", "com_probe", "reflex", "external_load",
                     "friction_probe"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")


BLOCKS: dict[str, type] = {
    "estimator": EstimatorParams,
    "allocator": AllocatorParams,
    "tracker": TrackerParams,
    "closing": ClosingParams,
    "slip_grip": SlipGripParams,
    "robust": RobustParams,
}
"""Block name -> its parameter dataclass, as nested in ControllerParams."""

OWNER: dict[str, str] = {f.name: block for block, cls in BLOCKS.items() for f in fields(cls)}
"""Field name -> the block that owns it (names are unique across blocks)."""
assert len(OWNER) == sum(len(fields(cls)) for cls in BLOCKS.values()), "field names must be unique"

BEFORE_THEY_EXISTED: dict[str, object] = {
    "mass_memory": 0.0, "com_probe": False, "reflex": False, "external_load": False,
    "mu_safety": 1.0, "friction_probe": False, "friction_press": 0.0, "plan_share": 1.0,
    "inertia_window": 0,
}
"""Fields whose default changed the controller's behaviour when they were added, with the
value that gives the code before them: a recording's parameters that lack such a field were
in effect with this value (`recorded_params`)."""


def recorded_params(data: dict) -> ControllerParams:
    """The parameters a recording holds (nested, as `to_dict` writes them), with the fields
    it lacks at their defaults, except BEFORE_THEY_EXISTED's, which take the value that the
    code which wrote the recording ran with."""
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    for name, value in BEFORE_THEY_EXISTED.items():
        block = OWNER[name]
        if isinstance(data.get(block), dict) and name not in data[block]:
            data[block][name] = value
    return ControllerParams.from_dict(data)


RENAMED: dict[str, str] = {"allocator": "solver"}
"""Flat preset names of the first release -> today's field names."""


@dataclass(frozen=True)
class ControllerParams:
    """All controller parameters: shared `contact_threshold` and one value per block.

    contact_threshold [N]: normal force above which a pad counts as in contact (the contact
    set every block sees). The blocks' fields are documented on their dataclasses.
    """

    contact_threshold: float = bounded(0.1, 0.0, 2.0)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    allocator: AllocatorParams = field(default_factory=AllocatorParams)
    tracker: TrackerParams = field(default_factory=TrackerParams)
    closing: ClosingParams = field(default_factory=ClosingParams)
    slip_grip: SlipGripParams = field(default_factory=SlipGripParams)
    robust: RobustParams = field(default_factory=RobustParams)

    def __post_init__(self) -> None:
        _check_numbers(self)
        for block, cls in BLOCKS.items():
            if not isinstance(getattr(self, block), cls):
                raise ValueError(f"ControllerParams.{block} must be a {cls.__name__}")

    def get(self, name: str):
        """A field's value by its flat name (e.g. "beta1")."""
        if name == "contact_threshold":
            return self.contact_threshold
        if name not in OWNER:
            raise ValueError(f"unknown parameter {name!r}; valid: {sorted(self.flat())}")
        return getattr(getattr(self, OWNER[name]), name)

    def with_changes(self, **changes) -> ControllerParams:
        """A copy with some fields changed, named flat or as {block: {field: value}}."""
        blocks: dict[str, dict] = {b: {} for b in BLOCKS}
        top = {}
        for name, value in changes.items():
            if name in BLOCKS:
                if not isinstance(value, dict):
                    raise ValueError(f"{name} must be a table of fields, got {value!r}")
                valid = {f.name for f in fields(BLOCKS[name])}
                unknown = set(value) - valid
                if unknown:
                    raise ValueError(
                        f"unknown {name} parameter(s) {sorted(unknown)}; valid: {sorted(valid)}"
                    )
                blocks[name].update(value)
            elif name == "contact_threshold":
                top[name] = value
            elif name in OWNER:
                blocks[OWNER[name]][name] = value
            else:
                raise ValueError(
                    f"unknown parameter {name!r}; valid: {sorted(self.flat())} "
                    f"or the blocks {sorted(BLOCKS)}"
                )
        nested = {b: replace(getattr(self, b), **c) for b, c in blocks.items() if c}
        return replace(self, **top, **nested)

    def changed_blocks(self, other: ControllerParams) -> set[str]:
        """Names of the blocks (and "contact_threshold") whose values differ from `other`."""
        out = {b for b in BLOCKS if getattr(self, b) != getattr(other, b)}
        if self.contact_threshold != other.contact_threshold:
            out.add("contact_threshold")
        return out

    def flat(self) -> dict:
        """Every field by its flat name."""
        out = {"contact_threshold": self.contact_threshold}
        for block in BLOCKS:
            out.update(asdict(getattr(self, block)))
        return out

    def to_dict(self) -> dict:
        """Nested: {"contact_threshold": ..., block: {field: value}}."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> ControllerParams:
        """From nested or flat data (see `read_preset` for translating old flat names)."""
        return cls().with_changes(**data)

    def save(self, path) -> Path:
        """Write a preset as nested JSON."""
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=2) + "\n")
        return path

    @classmethod
    def load(cls, path) -> ControllerParams:
        """Read a preset from a .json or .toml file (missing fields keep their defaults)."""
        return read_preset(path).params


@dataclass(frozen=True)
class PresetReport:
    """A loaded preset and what had to be translated from the old flat layout."""

    params: ControllerParams
    notes: tuple[str, ...] = ()


def translate_flat(data: dict) -> tuple[dict, list[str]]:
    """Old flat preset fields -> today's names, and a note per renamed field."""
    out, notes = {}, []
    for name, value in data.items():
        if name == "contact_threshold":  # it also set the weight estimator's threshold
            notes.append("'contact_threshold' now also sets estimator.weight_threshold")
            out[name] = out["weight_threshold"] = value
        elif name in RENAMED:
            notes.append(f"{name!r} is now {OWNER[RENAMED[name]]}.{RENAMED[name]}")
            out[RENAMED[name]] = value
        else:
            out[name] = value
    return out, notes


def read_preset(path) -> PresetReport:
    """Read a preset file (`safe_load`: bounded, UTF-8, nesting checked, numbers finite); an
    old flat preset is translated and the report says how."""
    from tacdexgrasp.core.safe_load import read_document

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"preset file not found: {path}")
    kind = "toml" if path.suffix == ".toml" else "json"
    data = read_document(path, "preset", kind, MAX_PRESET_BYTES)
    if not isinstance(data, dict):
        raise ValueError(f"preset {path} must hold a table of parameters")
    flat = {k: v for k, v in data.items() if not isinstance(v, dict)}
    notes: list[str] = []
    if set(flat) - {"contact_threshold"}:
        translated, notes = translate_flat(flat)
        notes.insert(0, f"preset {path.name} uses the flat layout of the first release")
        data = {**{k: v for k, v in data.items() if isinstance(v, dict)}, **translated}
    try:
        return PresetReport(ControllerParams.from_dict(data), tuple(notes))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"preset {path}: {exc}") from exc
