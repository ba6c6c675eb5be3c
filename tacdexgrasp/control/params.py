"""Controller parameters: one frozen value shared by every method and object."""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

ALLOCATORS = ("socp", "pyramid")
TRACKING = ("normal", "full")
PID_BASES = ("command", "measured")


@dataclass(frozen=True)
class ControllerParams:
    """Weights, limits, estimator windows and gains of the grasp controller.

    beta1, beta2: SOCP smoothness and force-penalty weights. gamma_up [N]: largest commanded
    normal force (the LEAP hand's limit). gamma_low [N]: static lower normal bound.
    mu_init, mass_init [kg]: initial estimates (the paper's 0.4 and 20 g, also floors).
    friction_margin: the cone and the tactile lower bound use friction_margin * mu~ (1 = the
    paper exactly). Without a margin a contact that slides shows |f_t| / f_n = mu, the window
    maximum gives mu~ = mu, and the lower bound |f_t| / mu~ then equals the present normal
    force: nothing raises the grip and the slide goes on.
    mu_window, weight_window: sliding-window lengths [ticks]. mu_smoothing: consecutive
    friction observations averaged before the window maximum (1 = the paper's raw maximum).
    contact_threshold [N]: normal force above which a pad counts as in contact.
    friction_threshold [N]: normal force above which a contact's |f_t| / f_n is used to
    estimate mu (small forces give noisy ratios, and a window maximum of noise over-estimates
    mu). kp [rad/(N*m)], ki [rad/(N*m*s)],
    kd [rad*s/(N*m)]: force-PID gains. max_step [rad]: joint target change per tick.
    tracking: which part of each force error f~ - f the PID drives to zero: "normal" (the
    paper's text: only normal components are regulated, tangential forces arise passively,
    which lets an elongated object's contacts share out the gravitational torque) or "full"
    (the whole vector, tau = J^T (f~ - f); it pulls the tangential forces towards the SOCP's
    torque-blind split, and elongated objects then turn in the grasp).
    pid_abduction: let the force PID move the fingers' abduction joints (False holds them at
    the grasp, so the PID acts in each finger's flexion plane).
    pid_base: "command" (q_cmd = q_cmd_prev + kp tau + ...: the command holds the servo
    deflection that carries the load) or "measured" (q_cmd = q + kp tau + ..., the paper's and
    the issue's formula, which re-bases that deflection away every tick).
    n1: closing steps of the grasping stage. closing_overshoot: how far beyond the planned
    grasp (in units of dq_grasp) a finger keeps closing while it finds no contact.
    allocator: "socp" (exact cone) or "pyramid" (linearised cone, for comparison).
    """

    beta1: float = 0.05
    beta2: float = 0.01
    gamma_up: float = 2.5
    gamma_low: float = 0.0
    mu_init: float = 0.4
    mass_init: float = 0.020
    friction_margin: float = 0.9
    mu_window: int = 300
    mu_smoothing: int = 1
    weight_window: int = 10
    contact_threshold: float = 0.1
    friction_threshold: float = 0.3
    kp: float = 0.2
    ki: float = 0.0
    kd: float = 0.0
    max_step: float = 0.05
    tracking: str = "normal"
    pid_abduction: bool = False
    pid_base: str = "command"
    n1: int = 20
    closing_overshoot: float = 1.0
    allocator: str = "socp"

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "pid_base":
                if value not in PID_BASES:
                    raise ValueError(f"pid_base must be one of {PID_BASES}, got {value!r}")
                continue
            if f.name == "tracking":
                if value not in TRACKING:
                    raise ValueError(f"tracking must be one of {TRACKING}, got {value!r}")
                continue
            if f.name == "pid_abduction":
                if not isinstance(value, bool):
                    raise ValueError(f"{f.name} must be true or false, got {value!r}")
                continue
            if f.name == "allocator":
                if value not in ALLOCATORS:
                    raise ValueError(f"allocator must be one of {ALLOCATORS}, got {value!r}")
                continue
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"{f.name} must be a finite number >= 0, got {value!r}")
        for name in ("mu_window", "mu_smoothing", "weight_window", "n1"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {getattr(self, name)!r}")
        if self.mu_init <= 0 or self.gamma_up <= 0 or self.max_step <= 0:
            raise ValueError("mu_init, gamma_up and max_step must be > 0")
        if not 0 < self.friction_margin <= 1:
            raise ValueError(f"friction_margin must be in (0, 1], got {self.friction_margin!r}")
        if self.gamma_low >= self.gamma_up:
            raise ValueError(f"gamma_low ({self.gamma_low}) must be below gamma_up")

    def with_changes(self, **changes) -> ControllerParams:
        """A copy with some fields changed; unknown names list the valid ones."""
        valid = {f.name for f in fields(self)}
        unknown = set(changes) - valid
        if unknown:
            raise ValueError(f"unknown parameter(s) {sorted(unknown)}; valid: {sorted(valid)}")
        return replace(self, **changes)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> ControllerParams:
        return cls().with_changes(**data)

    def save(self, path) -> Path:
        """Write a preset as JSON."""
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=2) + "\n")
        return path

    @classmethod
    def load(cls, path) -> ControllerParams:
        """Read a preset from a .json or .toml file (missing fields keep their defaults)."""
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"preset file not found: {path}")
        text = path.read_text()
        try:
            data = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
        except (ValueError, tomllib.TOMLDecodeError) as exc:
            raise ValueError(f"preset {path} is not valid {path.suffix[1:]}: {exc}") from exc
        if not isinstance(data, dict):
            raise ValueError(f"preset {path} must hold a table of parameters")
        return cls.from_dict(data)
