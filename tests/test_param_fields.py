"""One home for every parameter's range, default and unit: the dataclass fields
(`control.params`), read by `control.param_fields`, from which the console's sliders and the
what-if boxes are built."""

from __future__ import annotations

import pytest

from app.console.controls import PARAM_SLIDERS, slider_spec
from app.console.whatif_panel import NUMBER_FIELDS
from tacdexgrasp.control import allocation
from tacdexgrasp.control.param_fields import field_info, numeric_names
from tacdexgrasp.control.params import GAMMA_UP_MAX, AllocatorParams, ControllerParams


def test_every_numeric_parameter_describes_itself():
    defaults = ControllerParams().flat()
    names = numeric_names()
    assert set(names) == {n for n, v in defaults.items() if type(v) in (int, float)}
    for name in names:
        info = field_info(name)
        lo, hi = info.range
        assert lo <= info.default <= hi and info.default == defaults[name]
        assert lo <= info.slider[0] < info.slider[1] <= hi and info.step > 0
        assert info.integer == isinstance(defaults[name], int)


def test_unknown_or_non_numeric_names_are_refused_by_name():
    with pytest.raises(ValueError, match="unknown parameter 'beta3'"):
        field_info("beta3")
    with pytest.raises(ValueError, match="'solver' is not a number"):
        field_info("solver")


def test_the_ranges_are_the_parameters_own():
    assert field_info("gamma_up").range == (0.05, GAMMA_UP_MAX)
    assert field_info("gamma_up").unit == "N" and field_info("mass_init").unit == "kg"
    assert field_info("beta1").range == (0.0, 10.0)
    assert (allocation.DEFAULT_BETA1, allocation.DEFAULT_BETA2, allocation.DEFAULT_GAMMA_UP) == (
        AllocatorParams().beta1, AllocatorParams().beta2, AllocatorParams().gamma_up)


@pytest.mark.parametrize("name", [s[0] for s in PARAM_SLIDERS])
def test_every_slider_end_is_a_value_the_controller_accepts(name):
    label, lo, hi, step, scale = slider_spec(name)
    for shown in (lo, hi):
        value = int(shown) if scale == 0 else shown * scale
        assert ControllerParams().with_changes(**{name: value}).get(name) == pytest.approx(value)
    info = field_info(name)
    assert info.label in label and (info.unit == "" or label.endswith("]"))


def test_gamma_up_tops_out_at_the_parameters_maximum():
    """The UI went to 5 (slider) and 10 (what-if box) against a maximum of 3.5."""
    assert dict((s[0], s[3]) for s in PARAM_SLIDERS)["gamma_up"] == GAMMA_UP_MAX
    assert "gamma_up" in NUMBER_FIELDS and field_info("gamma_up").range[1] == GAMMA_UP_MAX
    with pytest.raises(ValueError, match=r"gamma_up must be in \[0.05, 3.5\]"):
        ControllerParams().with_changes(gamma_up=GAMMA_UP_MAX + 0.05)


def test_the_whatif_boxes_span_the_valid_range():
    for name in NUMBER_FIELDS:
        lo, hi = field_info(name).range
        ControllerParams().with_changes(**{name: lo})
        ControllerParams().with_changes(**{name: hi})
