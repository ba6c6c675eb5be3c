"""Several pads' taxel fields in one array pass: taxel sums, centres of pressure, shear.

`PadFields.of(readings)` stacks the readings' taxel forces taxel-major, (taxels, k, 3) [N],
when every pad has the same float64 grid (the sensors' usual case) and computes, per pad,
what `PadReading.taxel_sum` and `PadReading.center_of_pressure()` compute, with the same
reductions in the same order, so the very same bits (tests/test_pad_fields.py compares
them). The layout is chosen for numpy's reductions: a sum over taxels of a (taxels, 3)
array runs taxel by taxel, as a sum over the first axis of (taxels, k, 3) does for every pad
at once (one pass with rows of 3k values, cheaper than k passes); a sum over a whole
contiguous array (the summed press) runs pairwise, so it is taken over each pad's
contiguous row of a (k, taxels) copy. Pads with different grids, or float32 taxels (their
sums stay float32, as `taxel_sum`'s), are computed one by one.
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

    taxels: (n, k, 3) [N] the stacked taxel forces, taxel-major (n = rows * cols, each pad's
        taxels in its own row-major order; None when the grids differ).
    sums: (k, 3) [N] each pad's taxel sum (sensor frame).
    cops: (k, 2) [m] each pad's centre of pressure (zeros where it has none).
    has_cop: (k,) bool, whether the pad has one (its summed press >= COP_THRESHOLD, or NaN).
    """

    taxels: np.ndarray | None
    sums: np.ndarray
    cops: np.ndarray
    has_cop: np.ndarray

    def cop(self, k: int) -> np.ndarray | None:
        """(2,) [m] pad k's centre of pressure, or None (as `center_of_pressure()`)."""
        return self.cops[k] if self.has_cop[k] else None

    def shear(self, rows: list[int], press: np.ndarray) -> np.ndarray:
        """(len(rows), n, 2) the taxel shear (sensor x, y) [N] of pads `rows` over their
        press (len(rows),) [N], each pad's field contiguous in its own taxel order (as
        `taxel_forces[..., :2] / press` of its reading). Needs `taxels`."""
        every = rows == list(range(self.taxels.shape[1]))
        shear = self.taxels[:, :, :2] if every else self.taxels[:, rows, :2]  # (n, k, 2)
        fields = shear.transpose(1, 0, 2)  # (k, n, 2)
        return np.divide(fields, press[:, None, None], out=np.empty(fields.shape))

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
        if not same or len(grid) != 3 or grid[2] != 3:
            return cls._one_by_one(readings)
        k, n = len(readings), grid[0] * grid[1]
        taxels = np.empty((n, k, 3))
        for i, r in enumerate(readings):
            taxels[:, i] = r.taxel_forces.reshape(n, 3)
        sums = taxels.sum(axis=0)  # (k, 3), taxel by taxel as reshape(-1, 3).sum(axis=0)
        press = np.maximum(-taxels[:, :, 2], 0.0)  # (n, k) [N]
        total = np.ascontiguousarray(press.T).sum(axis=1)  # pairwise over each pad, as .sum()
        where = np.repeat(np.asarray(positions, float).reshape(n, 1, 2), k, axis=1)  # [m]
        moment = (press[:, :, None] * where).sum(axis=0)  # (k, 2) [N m], taxel by taxel
        has_cop = ~(total < COP_THRESHOLD)
        if all(has_cop.tolist()):  # every pad pressed: the same divisions, fewer calls
            cops = moment / total[:, None]
        else:
            cops = np.divide(moment, total[:, None], out=np.zeros_like(moment),
                             where=has_cop[:, None])
        return cls(taxels, sums, cops, has_cop)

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
