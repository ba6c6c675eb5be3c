"""What a front end needs to know about a controller parameter, read from its dataclass field.

Each numeric field of the parameter dataclasses (`control.params`) declares its default and
valid range, and the ones a front end offers also a label, a unit, a step and the span a
slider shows (`params.bounded`). `field_info` gathers them by flat name, so that the console's
sliders and the what-if boxes are built from the one place where the controller checks them.

    info = field_info("gamma_up")
    info.range, info.unit, info.step          # (0.05, 3.5), "N", 0.05
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, fields

from tacdexgrasp.control.params import BLOCKS, OWNER, ControllerParams


@dataclass(frozen=True)
class FieldInfo:
    """One numeric parameter.

    name: its flat name; block: the parameter block that owns it ("" for contact_threshold);
    label: a short name for a front end (the name when none is declared); unit: its SI unit
    ("" dimensionless); default; range (lo, hi): the valid values, as the dataclass checks
    them; step: an increment (1 for whole numbers); slider (lo, hi): the span a slider
    shows, within range; integer: a whole number.
    """

    name: str
    block: str
    label: str
    unit: str
    default: float
    range: tuple[float, float]
    step: float
    slider: tuple[float, float]
    integer: bool

    @property
    def label_with_unit(self) -> str:
        """"label [unit]", or the label alone when dimensionless."""
        return f"{self.label} [{self.unit}]" if self.unit else self.label


def _dataclass_field(name: str):
    cls = ControllerParams if name == "contact_threshold" else BLOCKS.get(OWNER.get(name, ""))
    for f in fields(cls) if cls is not None else ():
        if f.name == name:
            return f
    raise ValueError(f"unknown parameter {name!r}; valid: {sorted(ControllerParams().flat())}")


def _default_step(lo: float, hi: float, integer: bool) -> float:
    if integer:
        return 1
    span = hi - lo if math.isfinite(hi) else max(abs(lo), 1.0)
    return 10.0 ** math.floor(math.log10(span / 100.0))


def field_info(name: str) -> FieldInfo:
    """The numeric parameter `name` (flat, e.g. "beta1"); ValueError for an unknown or a
    non-numeric one, naming the valid ones."""
    f = _dataclass_field(name)
    if f.type not in ("float", "int"):
        raise ValueError(f"parameter {name!r} is not a number; numeric: {list(numeric_names())}")
    integer = f.type == "int"
    lo, hi = f.metadata.get("range", (0.0, math.inf))
    slider = f.metadata.get("slider", (lo, hi))
    if not lo <= slider[0] < slider[1] <= hi:
        raise ValueError(f"{name}: slider span {slider} must lie within its range [{lo}, {hi}]")
    return FieldInfo(
        name=name,
        block=OWNER.get(name, ""),
        label=f.metadata.get("label") or name,
        unit=f.metadata.get("unit", ""),
        default=f.default if f.default is not MISSING else float("nan"),
        range=(lo, hi),
        step=f.metadata.get("step", _default_step(lo, hi, integer)),
        slider=(type(f.default)(slider[0]), type(f.default)(slider[1])),
        integer=integer,
    )


def numeric_names() -> tuple[str, ...]:
    """Every numeric parameter's flat name, contact_threshold first, then block by block."""
    names = ["contact_threshold"]
    for cls in BLOCKS.values():
        names += [f.name for f in fields(cls) if f.type in ("float", "int")]
    return tuple(names)
