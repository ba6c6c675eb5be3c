"""What differs between two real rigs, drawn per episode from a seed.

`VariationRanges` holds the range of every drawn quantity with its reason; `draw_variation`
draws a `RigVariation` (the same seed gives the same rig), which the rig records so that a
result can report what the rig was. The controllers keep the nominal models: the difference
is the model mismatch they must survive.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from tacdexgrasp.core.types import FINGERS
from tacdexgrasp.hand.leap_hand import N_JOINTS
from tacdexgrasp.objects import FRICTION_RANGE, ObjectSpec
from tacdexgrasp.sim.xc330 import ServoDraw, XC330Config

Range = tuple[float, float]


@dataclass(frozen=True)
class VariationRanges:
    """Uniform ranges [lo, hi] of the per-episode draw; factors multiply the nominal value.

    current_gain: motor current per commanded unit, per servo: the servo regulates the
        current its own shunt measures; no tolerance is published, +-10% is a typical
        shunt-and-amplifier tolerance of a small servo board. It scales the P-D output and
        the goal-current limit alike; the servo still reports the commanded current.
    torque_constant: factor on 0.517 N*m/A, per servo: winding and magnet tolerance (~5%)
        and magnet temperature (NdFeB loses ~0.1%/K; a motor 40 K warm loses 4%): +-10%.
    zero_offset [rad]: +- offset of each encoder's zero from the kinematic zero, from where
        the printed links sit on the servo horns: +-1.5 deg, a chosen assembly tolerance.
    friction: factor on static and viscous gear friction, per servo; the least known value
        (no XC330 figure), so the widest range: 0.5-1.5.
    backlash: factor on the nominal 0.5 deg play, per servo: 0.5-1.5, as friction.
    pad_force_scale: factor on each pad's forces (taxels and resultant): Tac3D derives force
        from the elastomer's displacement through its stiffness, which differs between gels
        and with temperature: +-10%.
    pad_resultant_noise [N]: each pad's idle noise of the resultant, per axis (std), from
        the recorded frames: 0.5-1.8 mN.
    pad_normal_ratio: resultant / sum of taxels, normal axis, per pad: the recorded medians of
        sum / resultant, 1.01-1.06, on the two sensor models.
    pad_crosstalk: normal-to-tangential error of the resultant per newton pressed, per pad (in
        a drawn direction): the recorded median tangential difference, 0.09-0.14 N, at an
        assumed typical press of 3 N.
    object_mass, object_friction: factors on the object's nominal mass and friction: two
        samples of an everyday object differ by fill, moisture and packaging (+-10%); dry
        friction of everyday surfaces by humidity, dust and wear (+-15%).
    """

    current_gain: Range = (0.9, 1.1)
    torque_constant: Range = (0.9, 1.1)
    zero_offset: float = float(np.deg2rad(1.5))
    friction: Range = (0.5, 1.5)
    backlash: Range = (0.5, 1.5)
    pad_force_scale: Range = (0.9, 1.1)
    pad_resultant_noise: Range = (0.5e-3, 1.8e-3)
    pad_normal_ratio: Range = (1 / 1.06, 1 / 1.01)
    pad_crosstalk: Range = (0.09 / 3.0, 0.14 / 3.0)
    object_mass: Range = (0.9, 1.1)
    object_friction: Range = (0.85, 1.15)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "zero_offset":
                if not value >= 0:
                    raise ValueError(f"VariationRanges.zero_offset must be >= 0, got {value!r}")
                continue
            lo, hi = value
            if not 0 <= lo <= hi:
                raise ValueError(f"VariationRanges.{f.name} must be 0 <= lo <= hi, got {value!r}")

    @classmethod
    def nominal(cls) -> VariationRanges:
        """No variation: the data-sheet rig, calibrated pads, mid-range sensor noise."""
        noise = sum(cls.pad_resultant_noise) / 2
        one = (1.0, 1.0)
        return cls(
            current_gain=one,
            torque_constant=one,
            zero_offset=0.0,
            friction=one,
            backlash=one,
            pad_force_scale=one,
            pad_resultant_noise=(noise, noise),
            pad_normal_ratio=one,
            pad_crosstalk=(0.0, 0.0),
            object_mass=one,
            object_friction=one,
        )


@dataclass(frozen=True)
class PadDraw:
    """Per-pad sensor values of one rig, in FINGERS order.

    force_scale (4,); resultant_noise (4,) [N per axis]; normal_ratio (4,); crosstalk (4, 2)
    [N per N pressed] along the sensor's x and y.
    """

    force_scale: np.ndarray
    resultant_noise: np.ndarray
    normal_ratio: np.ndarray
    crosstalk: np.ndarray

    def calibration(self) -> np.ndarray:
        """(4, 3, 3) maps from the taxel sum to the reported resultant (sensor frame).

        A press reads negative z, so the tangential error is -crosstalk * f_z.
        """
        out = np.tile(np.eye(3), (len(FINGERS), 1, 1))
        out[:, 0, 2] = -self.crosstalk[:, 0]
        out[:, 1, 2] = -self.crosstalk[:, 1]
        out[:, 2, 2] = self.normal_ratio
        return out


@dataclass(frozen=True)
class RigVariation:
    """One drawn rig: its seed, servos, pads and object (mass [kg], friction)."""

    seed: int
    servos: ServoDraw
    pads: PadDraw
    object_mass: float | None
    object_friction: float | None
    object_mass_scale: float
    object_friction_scale: float

    def apply_to_object(self, spec: ObjectSpec | None) -> ObjectSpec | None:
        """The object as this rig has it (drawn mass and friction)."""
        if spec is None or self.object_mass is None:
            return spec
        return dataclasses.replace(spec, mass=self.object_mass, friction=self.object_friction)

    def to_dict(self) -> dict:
        """Plain JSON-able values (lists in LEAP joint order and FINGERS order)."""

        def plain(obj) -> dict:
            return {
                f.name: np.asarray(getattr(obj, f.name)).tolist() for f in dataclasses.fields(obj)
            }

        return {
            "seed": self.seed,
            "servos": plain(self.servos),
            "pads": plain(self.pads),
            "object_mass": self.object_mass,
            "object_friction": self.object_friction,
            "object_mass_scale": self.object_mass_scale,
            "object_friction_scale": self.object_friction_scale,
        }


def draw_variation(
    ranges: VariationRanges,
    seed: int,
    obj: ObjectSpec | None = None,
    servo: XC330Config | None = None,
) -> RigVariation:
    """Draw a rig from `ranges` with `seed` (same seed, same rig), around `servo`'s values."""
    servo = servo or XC330Config()
    rng = np.random.default_rng([int(seed), 1])

    def uniform(r: Range, size=None):
        return rng.uniform(r[0], r[1], size=size)

    n, p = N_JOINTS, len(FINGERS)
    friction = uniform(ranges.friction, n)
    servos = ServoDraw(
        current_gain=uniform(ranges.current_gain, n),
        torque_constant=servo.torque_constant * uniform(ranges.torque_constant, n),
        zero_offset=rng.uniform(-ranges.zero_offset, ranges.zero_offset, n),
        static_friction=servo.static_friction * friction,
        viscous_friction=servo.viscous_friction * friction,
        backlash=servo.backlash * uniform(ranges.backlash, n),
    )
    angle = rng.uniform(0.0, 2 * np.pi, p)
    crosstalk = uniform(ranges.pad_crosstalk, p)[:, None] * np.stack(
        [np.cos(angle), np.sin(angle)], axis=1
    )
    pads = PadDraw(
        force_scale=uniform(ranges.pad_force_scale, p),
        resultant_noise=uniform(ranges.pad_resultant_noise, p),
        normal_ratio=uniform(ranges.pad_normal_ratio, p),
        crosstalk=crosstalk,
    )
    k_mass, k_mu = float(uniform(ranges.object_mass)), float(uniform(ranges.object_friction))
    mass = friction_value = None
    if obj is not None:
        mass = obj.mass * k_mass
        friction_value = float(np.clip(obj.friction * k_mu, *FRICTION_RANGE))
    return RigVariation(int(seed), servos, pads, mass, friction_value, k_mass, k_mu)
