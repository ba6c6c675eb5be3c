"""Recorded against what-if: summed force, friction-cone margin, and the replay's limits.

Compared on the ticks where the recorded controller's blocks stepped and their answer was
the one recorded (transport ticks, not the tick a set-down began). Per tick the summed force
is sum_i |f_i| [N] over the fingers' targets (as F_max/G, `metrics`). The cone is that of
the recorded contact: its inward normal with the object's true mu where the recording has it
(simulation), else the recorded controller's mu~; a target's margin is mu f_n - |f_t| [N]
(negative: outside the cone, the contact would slip if it got that target).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tacdexgrasp.whatif.replay import ReplayTrace
from tacdexgrasp.whatif.stream import ObservationStream

LIMITS = (
    "open loop: the recorded contacts do not respond to the what-if targets (the object, the "
    "fingers and the measured forces are those of the recorded grasp)",
    "the tracker (force PID) is left out: what it would command depends on forces that would "
    "then have been different; only the estimator and allocator blocks are replayed",
)
"""The replay's limits, stated with every result."""


def compared_ticks(stream: ObservationStream) -> np.ndarray:
    """(n,) bool: the ticks whose recorded targets came from that tick's blocks."""
    setting_down = np.array([s == "setdown" for s in stream.stage], bool)
    return stream.stepped & ~setting_down


def cone_mu(stream: ObservationStream) -> tuple[np.ndarray, str]:
    """(n,) mu of the recorded contacts' cones and where it comes from ("true" or "mu~")."""
    if np.any(np.isfinite(stream.mu_true)):
        return stream.mu_true, "true"
    return stream.mu_est, "mu~"


def cone_margin(stream: ObservationStream, targets: np.ndarray, has: np.ndarray) -> np.ndarray:
    """(n, 4) [N] mu f_n - |f_t| of each target in its recorded contact's cone; NaN where
    the finger has no target or no contact."""
    mu, _ = cone_mu(stream)
    fn = np.einsum("nkj,nkj->nk", targets, stream.normals)
    ft = np.linalg.norm(targets - fn[..., None] * stream.normals, axis=2)
    margin = mu[:, None] * fn - ft
    return np.where(has & stream.in_contact, margin, np.nan)


def summed_force(targets: np.ndarray) -> np.ndarray:
    """(n,) [N] sum over fingers of |f_i|."""
    return np.linalg.norm(targets, axis=2).sum(axis=1)


def _peak(values: np.ndarray, mask: np.ndarray, times: np.ndarray) -> tuple[float, float]:
    """(peak value, its time [s]) over `mask` (NaN, NaN where empty)."""
    if not mask.any():
        return float("nan"), float("nan")
    k = np.flatnonzero(mask)[int(np.nanargmax(values[mask]))]
    return float(values[k]), float(times[k])


def _min(values: np.ndarray) -> float:
    return float(np.nanmin(values)) if np.any(np.isfinite(values)) else float("nan")


@dataclass(frozen=True)
class Comparison:
    """The summary of one what-if (see module doc). Forces [N], times [s], margins [N].

    ticks: recorded ticks; compared: ticks compared; weight: the object's weight
    (true where simulated, else the recorded mass estimate times g);
    peak_recorded / peak_whatif: peak summed target force and its time; peak_measured:
    peak summed measured force; margin_recorded / margin_whatif: least cone margin of any
    target; outside_recorded / outside_whatif: (tick, finger) targets outside their cone;
    first_outside_whatif: time the what-if first leaves a cone (NaN: never); cone_mu: "true"
    or "mu~"; max_target_change: largest |f_whatif - f_recorded| of a finger; held_whatif:
    ticks the what-if allocator failed on; changed: {field: [recorded, what-if]} of the
    parameters at the first compared tick; notes; limits. recording_complete: the writer
    closed the file; incomplete: "" or the notice that it did not, with the ticks read (the
    what-if covers only those).
    """

    recording: str
    method_recorded: str
    method_whatif: str
    ticks: int
    compared: int
    duration_s: float
    weight_n: float
    peak_recorded_n: float
    peak_recorded_at_s: float
    peak_whatif_n: float
    peak_whatif_at_s: float
    peak_measured_n: float
    margin_recorded_n: float
    margin_whatif_n: float
    outside_recorded: int
    outside_whatif: int
    first_outside_whatif_s: float
    cone_mu: str
    max_target_change_n: float
    held_whatif: int
    replay_s: float
    changed: dict = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    limits: tuple[str, ...] = LIMITS
    recording_complete: bool = True
    incomplete: str = ""

    @property
    def peak_change_n(self) -> float:
        """[N] what-if peak minus recorded peak summed force."""
        return self.peak_whatif_n - self.peak_recorded_n

    @property
    def margin_change_n(self) -> float:
        """[N] what-if least cone margin minus the recorded one (> 0: further inside)."""
        return self.margin_whatif_n - self.margin_recorded_n

    def to_dict(self) -> dict:
        """Plain values for JSON (NaN as None)."""
        out = {}
        for key, value in self.__dict__.items():
            if isinstance(value, float) and not np.isfinite(value):
                value = None
            out[key] = list(value) if isinstance(value, tuple) else value
        for key in ("peak_change_n", "margin_change_n"):
            value = getattr(self, key)
            out[key] = value if np.isfinite(value) else None
        return out


def compare(
    stream: ObservationStream,
    whatif: ReplayTrace,
    changed: dict,
    notes: tuple[str, ...] = (),
) -> Comparison:
    """The summary of `whatif` against what `stream` recorded (see module doc)."""
    mask = compared_ticks(stream)
    times = stream.times
    rec_sum, wi_sum = summed_force(stream.targets), summed_force(whatif.targets)
    peak_rec, at_rec = _peak(rec_sum, mask, times)
    peak_wi, at_wi = _peak(wi_sum, mask, times)
    peak_meas, _ = _peak(summed_force(stream.measured), mask, times)
    m_rec = cone_margin(stream, stream.targets, stream.has_target)[mask]
    m_wi = cone_margin(stream, whatif.targets, whatif.has_target)
    out_wi = np.nan_to_num(m_wi, nan=0.0) < 0.0
    first = np.flatnonzero(out_wi.any(axis=1) & mask)
    change = np.abs(whatif.targets - stream.targets)[mask]
    notes = list(notes)
    if stream.stepped.any() and not any(s in ("approach", "closing") for s in stream.control_stage):
        notes.append(
            "the recording starts after the grasp: the replayed estimators start empty, so "
            "their first window of ticks may differ from the recorded controller's"
        )
    return Comparison(
        recording=stream.path.name,
        method_recorded=stream.method[-1] if len(stream) else "",
        method_whatif=whatif.methods[-1] if whatif.methods else "",
        ticks=len(stream),
        compared=int(mask.sum()),
        duration_s=float(times[-1] - times[0]) if len(times) else 0.0,
        weight_n=stream.weight,
        peak_recorded_n=peak_rec,
        peak_recorded_at_s=at_rec,
        peak_whatif_n=peak_wi,
        peak_whatif_at_s=at_wi,
        peak_measured_n=peak_meas,
        margin_recorded_n=_min(m_rec),
        margin_whatif_n=_min(m_wi[mask]),
        outside_recorded=int((np.nan_to_num(m_rec, nan=0.0) < 0.0).sum()),
        outside_whatif=int(out_wi[mask].sum()),
        first_outside_whatif_s=float(times[first[0]]) if first.size else float("nan"),
        cone_mu=cone_mu(stream)[1],
        max_target_change_n=float(change.max()) if change.size else 0.0,
        held_whatif=int((whatif.held & mask).sum()),
        replay_s=whatif.wall_s,
        changed=changed,
        notes=tuple(notes),
        recording_complete=stream.complete,
        incomplete="" if stream.complete else (
            f"the recording is incomplete ({stream.problem}); the what-if covers the "
            f"{len(stream)} ticks read"
        ),
    )


def faithfulness(stream: ObservationStream, replayed: ReplayTrace) -> float:
    """[N] the largest difference between the replayed and the recorded targets on the
    compared ticks (inf if a finger has a target in one and not the other): a replay with
    the recorded parameters must give 0 (to 1e-6 N)."""
    mask = compared_ticks(stream)
    if np.any(replayed.has_target[mask] != stream.has_target[mask]):
        return float("inf")
    diff = np.abs(replayed.targets[mask] - stream.targets[mask])
    return float(diff.max()) if diff.size else 0.0
