"""A physically motivated simulator of the snap and slide motions of S and K.

``simulate(motion, parts=, per_part=, seed=, sensor=)`` returns a
:class:`~core.recordings.Dataset` of guarded motions, each holding one labelled transient
(``snap``: the latch releases; ``slide``: the switch drops into its slot), recorded by the
force/torque sensor beneath the fixture (S) or by the robot's joint torques (K).

Modules: ``common`` (grids, profiles, oscillators), ``snap`` and ``slide`` (the contact
mechanics), ``sensors`` (fixture modes, lever arms, Jacobian, friction, noise), ``dataset``.
"""

from .dataset import simulate

__all__ = ["simulate"]
