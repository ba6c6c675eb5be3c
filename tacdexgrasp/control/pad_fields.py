"""Several pads' taxel fields in one array pass: taxel sums and centres of pressure.

`PadFields.of(readings)` stacks the readings' taxel forces (k, rows, cols, 3) [N] when every
pad has the same grid (the sensors' usual case) and computes, per pad, what
`PadReading.taxel_sum` and `PadReading.center_of_pressure()` compute, with the same
reductions over the same axes, so the very same bits (tests/test_pad_fields.py compares
them): a sum over a pad's taxels in the stacked array runs in the same order as over the
pad's own array. Pads with different grids are computed one by one, and so are
float32 ones (their sums stay float32, as `taxel_sum`'s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tacdexgrasp.core.types import PadReading

COP_THRESHOLD = 1e-3
"""[N] below this summed press a pad has no centre of pressure (`center_of_pressure`'s)."""


@dataclass(frozen=True)
class PadFields:
    """Per-pad values of k readings, in their order.

    forces: (k, rows, cols, 3) [N] the stacked taxel forces (None when the grids differ).
    sums: (k, 3) [N] each pad's taxel sum (sensor frame).
    cops: (k, 2) [m] each pad's centre of pressure (zeros where it has none).
    has_cop: (k,) bool, whether the pad has one (its summed press >= COP_THRESHOLD, or NaN).
    """

    forces: np.ndarray | None
    sums: np.ndarray
    cops: np.ndarray
    has_cop: np.ndarray

    def cop(self, k: int) -> np.ndarray | None:
        """(2,) [m] pad k's centre of pressure, or None (as `center_of_pressure()`)."""
        return self.cops[k] if self.has_cop[k] else None

    @classmethod
    def of(cls, readings: list[PadReading]) -> PadFields:
        """The fields of `readings` (at least one; module doc)."""
        first = readings[0]
        grid, positions = first.taxel_forces.shape, first.taxel_positions
        same = first.taxel_forces.dtype == np.float64 and all(
            r.taxel_forces.shape == grid and r.taxel_forces.dtype == np.float64
            and (r.taxel_positions is positions or np.array_equal(r.taxel_positions, positions))
            for r in readings[1:]
        )
        if not same:
            return cls._one_by_one(readings)
        k = len(readings)
        forces = np.stack([r.taxel_forces for r in readings])
        sums = forces.reshape(k, -1, 3).sum(axis=1)
        press = np.maximum(-forces[..., 2], 0.0)  # (k, rows, cols) [N]
        total = press.reshape(k, -1).sum(axis=1)
        moment = (press[..., None] * positions).reshape(k, -1, 2).sum(axis=1)  # [N m]
        has_cop = ~(total < COP_THRESHOLD)
        cops = np.divide(moment, total[:, None], out=np.zeros_like(moment),
                         where=has_cop[:, None])
        return cls(forces, sums, cops, has_cop)

    @classmethod
    def _one_by_one(cls, readings: list[PadReading]) -> PadFields:
        k = len(readings)
        sums, cops, has_cop = np.empty((k, 3)), np.zeros((k, 2)), np.zeros(k, dtype=bool)
        for i, r in enumerate(readings):
            sums[i] = r.taxel_sum
            cop = r.center_of_pressure(COP_THRESHOLD)
            if cop is not None:
                cops[i], has_cop[i] = cop, True
        return cls(None, sums, cops, has_cop)
