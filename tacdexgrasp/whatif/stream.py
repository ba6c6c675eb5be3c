"""What the controller saw at each recorded tick, read back from a recording (.rrd).

The estimator and allocator blocks of the replayable methods consume, per transport tick,
the contacts (finger, inward normal n with its tangents d, c = `tangent_basis(n)`, the
measured world force on the object) and the hand's acceleration; the loop around them
needs the stage whose logic ran on the frame (new grasp: the blocks reset; transport: they
step) and the parameters in effect. `ObservationStream` holds exactly those, one row per
recorded tick, plus what the recorded controller answered (targets, mu~, G~) to compare
with. Recordings of layout version 4 hold all of it (see `recording.layout`); older ones
raise `MissingObservations`, naming what they lack.

The improved method's slip detector (`control.slip_detector`) also reads the taxel fields,
the measured joints and the wrist's pose: they are read back too (taxels and poses at float32
precision; its slip verdicts come out as the recorded run's). The recording keeps the raw
frame's taxels, the controller saw the checked frame (`sensor_health`): the two are the same
while no pad is faulty; a pad taken out of use, a dropout filled or a stand-in is not
rebuilt. Not read: joint velocities and efforts. World frame, SI units, fingers in
`types.FINGERS` order.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path

import numpy as np

from tacdexgrasp.control.contact import Contact
from tacdexgrasp.control.method import Observation
from tacdexgrasp.control.params import ControllerParams, recorded_params
from tacdexgrasp.control.tactile_contacts import ContactSet
from tacdexgrasp.core.safe_load import parse_text
from tacdexgrasp.core.types import FINGERS, JointState, PadReading, TactileFrame, WristState
from tacdexgrasp.recording import layout as L
from tacdexgrasp.recording.mapping import FIELDS
from tacdexgrasp.recording.reader import RecordingError, read_recording

OBSERVED: dict[str, tuple[str, tuple[str, ...]]] = {
    "in_contact": ("which fingers touch", tuple(L.contact_flags(f) for f in FINGERS)),
    "normals": ("contact normals", tuple(L.contact_normal(f) for f in FINGERS)),
    "measured_forces": ("measured contact forces", tuple(L.force_measured(f) for f in FINGERS)),
    "wrist_acceleration": ("the hand's acceleration", (L.WRIST_ACCELERATION,)),
    "control_stage": ("the stage the controller ran", (L.CONTROL_STAGE,)),
    "controller_params": ("the parameters in effect", (L.PARAMS_LOG,)),
}
"""TickRecord field -> (what it is, the entities that hold it): the observations a replay
needs. A recording lacking any of them is refused (`MissingObservations`)."""

COMPARED = ("target_forces", "has_target", "mu_est", "mass_est", "gravity_est")
"""TickRecord fields of the recorded controller's answers (compared with the replay)."""

CONTEXT = ("stage", "method", "contact_points", "mu_true", "mass_true", "q", "wrist_position",
           "wrist_rotation", "taxels")
"""TickRecord fields read for context (the stage after the tick, the truth where simulated)
and for the contacts' Jacobians (measured joints and hand pose)."""

TRANSPORT_STAGES = frozenset({"grasped", "transport", "done"})
"""Stages in which the method's estimator and allocator step (`GraspMethod.transport_step`)."""

GRASP_STAGES = frozenset({"approach", "closing"})
"""Stages of a new grasp: `GraspMethod.begin` resets every block."""


def _constant(shape, value: float) -> np.ndarray:
    a = np.full(shape, value)
    a.setflags(write=False)
    return a


_NAN3, _NAN33, _NAN16 = _constant(3, np.nan), _constant((3, 3), np.nan), _constant(16, np.nan)
_NO_JACOBIANS = [_constant((m, 3, 16), 0.0) for m in range(len(FINGERS) + 1)]
"""Read-only stand-ins for what the replayed blocks do not read (shared by every tick)."""

_KINEMATICS = []
"""The hand's kinematics, built on the first replayed tick that needs Jacobians."""


def _jacobians(q, position, rotation, contacts) -> np.ndarray:
    """(m, 3, 16) world Jacobians [m/rad] of the contact points at the recorded joints and
    hand pose (as `tactile_contacts.contacts_from_frame` computes them); zeros where the
    recording has no joints."""
    if not contacts:
        return _NO_JACOBIANS[0]
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(rotation))):
        return _NO_JACOBIANS[len(contacts)]
    if not _KINEMATICS:
        from tacdexgrasp.hand.kinematics import HandKinematics

        _KINEMATICS.append(HandKinematics())
    kin = _KINEMATICS[0]
    kin.update(q)
    return np.array([
        rotation @ kin.point_jacobian(c.finger, rotation.T @ (c.position - position))
        for c in contacts
    ])


def _tangent_bases(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangents (d, c), each (..., 3), of unit normals (..., 3), as
    `contact.tangent_basis` chooses them (one normal at a time), for all rows at once."""
    n0, n1, n2 = normals[..., 0], normals[..., 1], normals[..., 2]
    use_x = np.abs(n0) < 0.9  # helper X = (1, 0, 0): d = X x n; else Y = (0, 1, 0)
    d = np.stack(
        [np.where(use_x, 0.0, n2), np.where(use_x, -n2, 0.0), np.where(use_x, n1, -n0)], axis=-1
    )
    with np.errstate(invalid="ignore", divide="ignore"):  # rows without a contact are NaN
        d /= np.sqrt((d * d).sum(axis=-1, keepdims=True))
    c = np.cross(normals, d)
    for a in (d, c):
        a.flags.writeable = False
    return d, c


class MissingObservations(RecordingError):
    """A recording without the observation entities a what-if replay needs; `missing`
    lists the entities."""

    def __init__(self, message: str, missing: tuple[str, ...]):
        super().__init__(message)
        self.missing = missing


@dataclass(frozen=True)
class ObservationStream:
    """One recording's observations and recorded answers, one row per tick (n ticks).

    path; ticks (n,), times (n,) [s]; stage (n,) after the tick, control_stage (n,) the stage
    whose logic ran on the tick's frame ("" none); method (n,) names; params (n,) the
    ControllerParams in effect; in_contact (n, 4) bool; normals (n, 4, 3) unit inward;
    measured (n, 4, 3) [N] on the object; points (n, 4, 3) [m] (float32 precision);
    acceleration (n, 3) [m/s^2]; recorded targets (n, 4, 3) [N], has_target (n, 4);
    mu_est, mass_est [kg] (n,), gravity_est (n, 3) [N]; mu_true, mass_true (n,) (NaN on
    the real rig); q (n, 16) [rad] measured joints, wrist_position (n, 3) [m] and
    wrist_rotation (n, 3, 3), for the contacts' Jacobians; episode: the recording's episode
    property; complete: the writer closed the file (False: a cut or killed recording, read
    up to its last whole message), problem: why not ("" when complete).
    """

    path: Path
    ticks: np.ndarray
    times: np.ndarray
    stage: tuple[str, ...]
    control_stage: tuple[str, ...]
    method: tuple[str, ...]
    params: tuple[ControllerParams, ...]
    in_contact: np.ndarray
    normals: np.ndarray
    measured: np.ndarray
    points: np.ndarray
    acceleration: np.ndarray
    targets: np.ndarray
    has_target: np.ndarray
    mu_est: np.ndarray
    mass_est: np.ndarray
    gravity_est: np.ndarray
    mu_true: np.ndarray
    mass_true: np.ndarray
    q: np.ndarray
    wrist_position: np.ndarray
    wrist_rotation: np.ndarray
    episode: dict
    complete: bool = True
    problem: str = ""
    taxels: np.ndarray | None = None
    """(n, 4, rows, cols, 3) [N] the recorded taxel fields (None: not read)."""
    _observations: dict = field(default_factory=dict, compare=False, repr=False)
    """Observations built so far, by row (a second what-if on the stream reuses them)."""

    @cached_property
    def tangents(self) -> tuple[np.ndarray, np.ndarray]:
        """(d, c), each (n, 4, 3): the unit tangents of every row's normals, as
        `contact.tangent_basis` chooses them (NaN where a finger has no contact)."""
        return _tangent_bases(self.normals)

    def __len__(self) -> int:
        return len(self.ticks)

    @property
    def stepped(self) -> np.ndarray:
        """(n,) bool: the ticks on which the recorded controller's estimator and allocator
        stepped (a good frame in a transport stage)."""
        return np.array([s in TRANSPORT_STAGES for s in self.control_stage], bool)

    @property
    def weight(self) -> float:
        """[N] the object's true weight where recorded (simulation), else the recorded
        controller's last mass estimate times g (NaN without either)."""
        from tacdexgrasp.core.types import GRAVITY

        true = self.mass_true[np.isfinite(self.mass_true)]
        if true.size:
            return float(true[-1] * GRAVITY)
        est = self.mass_est[self.stepped & np.isfinite(self.mass_est)]
        return float(est[-1] * GRAVITY) if est.size else float("nan")

    def observation(self, k: int) -> Observation:
        """The Observation the controller had at row k, as far as its estimator and
        allocator read it: contacts and the wrist's acceleration. What they do not read is
        NaN (joints, wrist pose) or empty (the tactile frame's pads; its stamp is the tick's
        time), so that a block that started reading it would fail loudly, not silently."""
        if k in self._observations:
            return self._observations[k]
        ds, cs = self.tangents
        contacts = [
            Contact(FINGERS[i], self.points[k, i], self.normals[k, i], ds[k, i], cs[k, i],
                    self.measured[k, i])
            for i in np.flatnonzero(self.in_contact[k])
        ]
        t = float(self.times[k])
        J = _jacobians(self.q[k], self.wrist_position[k], self.wrist_rotation[k], contacts)
        obs = Observation(
            TactileFrame(t, int(self.ticks[k]), self._pads(k)),
            JointState(t, np.asarray(self.q[k], float), _NAN16, _NAN16),
            WristState(t, np.asarray(self.wrist_position[k], float),
                       np.asarray(self.wrist_rotation[k], float), _NAN3, self.acceleration[k],
                       _NAN3),
            ContactSet(tuple(contacts), J, {}),
        )
        self._observations[k] = obs
        return obs

    def _pads(self, k: int) -> dict:
        """Row k's recorded taxel fields as pad readings of every finger (their resultant the
        taxels' sum), as the checked frame holds them when no pad is faulty; none where the
        recording holds no taxels."""
        if self.taxels is None or self.taxels.ndim != 5 or len(self.taxels) <= k:
            return {}
        rows, cols = self.taxels.shape[2:4]
        positions = _taxel_positions(int(rows), int(cols))
        return {
            f: PadReading(f, np.asarray(self.taxels[k, i], float), positions)
            for i, f in enumerate(FINGERS)
        }


@lru_cache(maxsize=4)
def _taxel_positions(rows: int, cols: int) -> np.ndarray:
    """(rows, cols, 2) [m] taxel centres of a rows x cols pad (the sensor model's grid; one
    read-only array per grid, shared by every replayed pad)."""
    from tacdexgrasp.sim.tactile import TactileConfig

    positions = TactileConfig(rows=rows, cols=cols).taxel_positions()
    positions.flags.writeable = False
    return positions


def _missing(rec) -> list[tuple[str, str]]:
    """[(entity, what it is)] of the observation entities the recording lacks."""
    have = set(rec.entities)
    return [(e, what) for what, entities in OBSERVED.values() for e in entities if e not in have]


def _parse_params(texts: list[str], fallback: dict) -> tuple[ControllerParams, ...]:
    """The ControllerParams of every tick from the recorded JSON texts (parsed once per
    change); ticks before the first text take `fallback` (the params property)."""
    cache: dict[str, ControllerParams] = {}
    start = recorded_params(fallback) if fallback else ControllerParams()
    out = []
    for text in texts:
        if text not in cache:
            data = parse_text(text, "json", "the recording's controller parameters",
                              RecordingError) if text else None
            cache[text] = recorded_params(data) if text else start
        out.append(cache[text])
    return tuple(out)


def _entities(names) -> set[str]:
    """The recording entities that hold the TickRecord fields `names` (the joints, the hand
    pose and the taxels included: a field read without its entities comes back as its
    fill, NaN or zeros)."""
    wanted = set(names)
    return {e for f in FIELDS if f.name in wanted for e in f.codec.entities()}


def load_stream(path) -> ObservationStream:
    """Read the observations of the recording at `path` (see module doc).

    Raises RecordingError for a file that is no readable recording, MissingObservations
    for one without the observation entities (an older layout, or another writer)."""
    names = (*OBSERVED, *COMPARED, *CONTEXT)
    rec = read_recording(path, entities=_entities(names))
    if len(rec) == 0:
        raise RecordingError(f"{rec.path}: the recording holds no ticks")
    missing = _missing(rec)
    if missing:
        version = rec.properties.get(L.PROP_LAYOUT, {}).get("layout_version", "?")
        listed = "; ".join(f"{e} ({what})" for e, what in missing)
        raise MissingObservations(
            f"{rec.path.name} lacks the observations a what-if replay needs: {listed}. It was "
            f"written with layout version {version}; version {L.LAYOUT_VERSION} recordings "
            "hold them: record the episode again",
            tuple(e for e, _ in missing),
        )
    col = rec.fields(names)
    return ObservationStream(
        path=rec.path,
        ticks=rec.ticks.copy(),
        times=rec.times.copy(),
        stage=tuple(col["stage"]),
        control_stage=tuple(col["control_stage"]),
        method=tuple(m or rec.episode.get("method", "") for m in col["method"]),
        params=_parse_params(col["controller_params"], rec.params),
        in_contact=col["in_contact"],
        normals=col["normals"],
        measured=col["measured_forces"],
        points=col["contact_points"],
        acceleration=col["wrist_acceleration"],
        targets=col["target_forces"],
        has_target=col["has_target"],
        mu_est=col["mu_est"],
        mass_est=col["mass_est"],
        gravity_est=col["gravity_est"],
        mu_true=col["mu_true"],
        mass_true=col["mass_true"],
        q=col["q"],
        wrist_position=col["wrist_position"],
        wrist_rotation=col["wrist_rotation"],
        taxels=col["taxels"],
        episode=dict(rec.episode),
        complete=bool(rec.complete) and not rec.problem,
        problem=str(rec.problem),
    )
