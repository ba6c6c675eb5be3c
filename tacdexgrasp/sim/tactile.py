"""Tac3D-style tactile synthesis from MuJoCo contacts.

Each fingertip pad is a grid of taxels over its 20 x 20 mm sensing face. Every contact that
touches the sensing face spreads its force over the taxels around it (a Gaussian patch,
normalised so that the taxels sum exactly to the contact force). Contacts on other parts of
the finger, or outside the face, are not sensed, as on the real sensor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from tacdexgrasp.core.types import FINGERS, PadReading, TactileFrame
from tacdexgrasp.hand.leap_hand import PAD_LINKS, PAD_SIZE

EDGE_TOLERANCE = 5e-4
"""Contacts this close outside the sensing face's edge [m] still count (MuJoCo puts box
contacts exactly on the edge)."""


@dataclass(frozen=True)
class TactileConfig:
    """Sensor model.

    rows, cols: taxel grid; rate_hz: frame rate [Hz]; latency_frames: frames between
    sampling and delivery; noise_std: Gaussian noise per taxel force component [N];
    dropout: probability that a frame is lost; spread: std of the pressure patch around
    each contact point [m]; face_depth: how far behind or ahead of the face a contact
    still counts as on it [m]; max_normal_angle: largest angle between a contact normal
    and the pad normal that is sensed [rad].
    """

    rows: int = 10
    cols: int = 10
    rate_hz: float = 30.0
    latency_frames: int = 1
    noise_std: float = 0.001
    dropout: float = 0.0
    spread: float = 0.0015
    face_depth: float = 0.003
    max_normal_angle: float = 1.2

    def __post_init__(self) -> None:
        if not (isinstance(self.rows, int) and isinstance(self.cols, int)):
            raise ValueError("TactileConfig.rows and cols must be integers")
        if not (2 <= self.rows <= 64 and 2 <= self.cols <= 64):
            raise ValueError(f"taxel grid must be 2..64 per side, got {self.rows}x{self.cols}")
        if not 0 < self.rate_hz <= 1000:
            raise ValueError(f"rate_hz must be in (0, 1000], got {self.rate_hz}")
        if self.latency_frames < 0:
            raise ValueError("latency_frames must be >= 0")
        if self.noise_std < 0 or not 0 <= self.dropout < 1:
            raise ValueError("noise_std must be >= 0 and dropout in [0, 1)")

    def taxel_positions(self) -> np.ndarray:
        """(rows, cols, 2) taxel centres in the pad plane [m]."""
        half = PAD_SIZE / 2
        xs = -half + (np.arange(self.rows) + 0.5) * PAD_SIZE / self.rows
        ys = -half + (np.arange(self.cols) + 0.5) * PAD_SIZE / self.cols
        return np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)


@dataclass(frozen=True)
class PadContact:
    """One simulator contact on a sensing face: point and force on the object, world."""

    finger: str
    position: np.ndarray
    force_on_object: np.ndarray
    normal: np.ndarray


class TaxelSynthesizer:
    """Turns the contacts of a MuJoCo state into pad readings (no noise, no latency)."""

    def __init__(self, model: mujoco.MjModel, config: TactileConfig):
        self.config = config
        self._pad_body = {f: model.body(PAD_LINKS[f]).id for f in FINGERS}
        self._pad_geom = {model.geom(f"{f}_pad_geom").id: f for f in FINGERS}
        self._is_pad = np.zeros(model.ngeom + 1, dtype=bool)
        """Per geom id (and -1, a flex side, last): whether it is a pad."""
        self._is_pad[list(self._pad_geom)] = True
        self._positions = config.taxel_positions()
        self._force = np.zeros(6)
        # the patch on the grid's axes: the taxel at (i, j) is at (xs[i], ys[j])
        self._xs = np.ascontiguousarray(self._positions[:, 0, 0]).reshape(-1, 1)
        self._ys = np.ascontiguousarray(self._positions[0, :, 1]).reshape(1, -1)
        self._spread2 = config.spread**2
        self._cos_max = float(np.cos(config.max_normal_angle))
        self._half = PAD_SIZE / 2 + EDGE_TOLERANCE
        self._finger_index = {f: k for k, f in enumerate(FINGERS)}

    @property
    def positions(self) -> np.ndarray:
        """(rows, cols, 2) taxel centres in the pad plane [m] (every reading's, shared)."""
        return self._positions

    def pad_contacts(self, model: mujoco.MjModel, data: mujoco.MjData) -> list[PadContact]:
        """Every contact touching a pad geom, with the force the pad applies [N]."""
        if data.ncon == 0:
            return []
        contacts = data.contact
        geoms = contacts.geom
        touching = np.flatnonzero(np.logical_or.reduce(self._is_pad[geoms], axis=1))
        if len(touching) == 0:
            return []
        frames, points = contacts.frame, contacts.pos
        pad_geom, force, contact_force = self._pad_geom, self._force, mujoco.mj_contactForce
        out = []
        for i in touching.tolist():
            g1 = int(geoms[i, 0])
            if g1 in pad_geom:
                finger, sign = pad_geom[g1], 1.0
            else:
                finger, sign = pad_geom[int(geoms[i, 1])], -1.0
            contact_force(model, data, i, force)
            frame = frames[i].reshape(3, 3)
            # frame rows: normal (geom1 -> geom2), tangents; the force acts on geom2.
            force_on_geom2 = frame.T @ force[:3]
            out.append(PadContact(finger, points[i].copy(), sign * force_on_geom2, sign * frame[0]))
        return out

    def readings(self, model, data, contacts: list[PadContact] | None = None) -> dict:
        """Noise-free PadReading per finger from the current state."""
        taxels, normals = self.taxel_forces(model, data, contacts)
        return {
            f: PadReading(f, taxels[k], self._positions, normals[k])
            for k, f in enumerate(FINGERS)
        }

    def taxel_forces(
        self, model, data, contacts: list[PadContact] | None = None
    ) -> tuple[np.ndarray, list[np.ndarray | None]]:
        """The noise-free taxel forces [N] of the current state, all pads in one new array
        (fingers, rows, cols, 3) in FINGERS order, and each pad's contact normal (None where
        nothing touches it); the numbers `readings` gives."""
        if contacts is None:
            contacts = self.pad_contacts(model, data)
        cfg = self.config
        out = np.zeros((len(FINGERS), cfg.rows, cfg.cols, 3))
        normals: list[np.ndarray | None] = [None] * len(FINGERS)
        if not contacts:
            return out, normals
        groups: list[list[PadContact]] = [[] for _ in FINGERS]
        index = self._finger_index
        for c in contacts:
            groups[index[c.finger]].append(c)
        cos_max, half, depth = self._cos_max, self._half, cfg.face_depth
        for k, mine in enumerate(groups):
            if not mine:
                continue
            taxels = out[k]
            body = self._pad_body[FINGERS[k]]
            Rt = data.xmat[body].reshape(3, 3).T  # sensor-from-world
            origin = data.xpos[body]
            normal_sum = np.zeros(3)
            for c in mine:
                local = Rt @ (c.position - origin)
                n_local = Rt @ c.normal
                x, y, z = local.tolist()
                on_face = (
                    abs(x) <= half and abs(y) <= half and abs(z) <= depth
                    and n_local[2] >= cos_max
                )  # fmt: skip
                if not on_face:
                    continue
                weights = self._patch_at(x, y)
                force = Rt @ c.force_on_object
                # taxels report the force of the object on the sensor
                taxels -= weights[..., None] * force
                normal_sum += n_local * max(float(n_local @ force), 0.0)
            norm = math.sqrt(normal_sum.dot(normal_sum))  # np.linalg.norm, exactly
            if norm > 1e-9:
                normals[k] = normal_sum / norm
        return out, normals

    def _patch(self, centre: np.ndarray) -> np.ndarray:
        return self._patch_at(float(centre[0]), float(centre[1]))

    def _patch_at(self, x: float, y: float) -> np.ndarray:
        """The normalised Gaussian patch around (x, y) [m] in the pad plane: the squared
        distances on the grid's axes, added per taxel (as summing the taxel's two squared
        offsets)."""
        d2 = np.square(self._xs - x) + np.square(self._ys - y)
        w = np.exp(-0.5 * d2 / self._spread2)
        return w / np.add.reduce(w, axis=None)  # w.sum(), without its wrapper


class TactileStream:
    """Sensor timing on top of the synthesizer: frame rate, latency, noise and dropout."""

    def __init__(self, model: mujoco.MjModel, config: TactileConfig, seed: int = 0):
        self.config = config
        self.synth = TaxelSynthesizer(model, config)
        self._rng = np.random.default_rng(seed)
        self._pending: list[TactileFrame] = []
        self._latest: TactileFrame | None = None
        self._sequence = 0
        self.next_sample_time = 0.0

    @property
    def period(self) -> float:
        """Frame period [s]."""
        return 1.0 / self.config.rate_hz

    def due(self, time: float) -> bool:
        """Whether a frame is to be sampled at simulation time `time` [s]."""
        return time + 1e-9 >= self.next_sample_time

    def sample(self, model, data) -> None:
        """Sample the pads now; the frame is delivered `latency_frames` samples later."""
        self.next_sample_time += self.period
        if self.next_sample_time < data.time:
            self.next_sample_time = data.time + self.period
        taxels, normals = self.synth.taxel_forces(model, data)
        if self.config.noise_std > 0:
            # one draw for all pads: the same numbers as one normal(0, std) draw per pad in
            # FINGERS order
            taxels = taxels + self._rng.normal(0.0, self.config.noise_std, taxels.shape)
        positions = self.synth.positions
        readings = {
            f: PadReading(f, taxels[k], positions, normals[k]) for k, f in enumerate(FINGERS)
        }
        self._sequence += 1
        self._pending.append(TactileFrame(float(data.time), self._sequence, readings))
        while len(self._pending) > self.config.latency_frames:
            frame = self._pending.pop(0)
            if self._rng.random() >= self.config.dropout:
                self._latest = frame

    def latest(self) -> TactileFrame | None:
        """The newest delivered frame (None before the first)."""
        return self._latest

    def reset(self) -> None:
        self._pending.clear()
        self._latest = None
        self.next_sample_time = 0.0
