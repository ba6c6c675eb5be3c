"""The simulation's physics settings as plain numbers, without MuJoCo.

`sim.physics.apply_options` puts them on every scene; the object descriptions
(`tacdexgrasp.objects`) check an object against them (the friction floor, the flex step
limit) without loading the simulator.
"""

from __future__ import annotations

TIMESTEP = 1e-3
"""Physics step [s] (1 kHz)."""

IMPRATIO = 10.0
"""Ratio of frictional to normal constraint impedance; reduces creep of held objects."""

NOSLIP_ITERATIONS = 30
"""Post-solve no-slip iterations: a held object stays put, too small a squeeze still slips.
10 iterations still let a bar pinched off its centre of mass turn about 1.7 deg/s; 30 cut
that to about 0.1 deg/s (tests/test_physics_honesty.py)."""

HAND_FRICTION = 0.1
"""Friction of hand, pad and table geoms. MuJoCo takes the larger friction of the two
geoms in contact, so every contact with an object uses the object's own coefficient."""

CONTACT_CONDIM = 3
"""Point contacts with a Coulomb (elliptic) cone: slip starts when |f_t| / f_n reaches mu."""
