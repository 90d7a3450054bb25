"""A physically motivated simulator of the snap and slide motions of S and K.

``simulate(motion, parts=, per_part=, seed=, sensor=, difficulty=, long_log=)`` returns a
:class:`~core.recordings.Dataset` of guarded motions, each holding one labelled transient
(``snap``: the latch releases; ``slide``: the switch drops into its slot), recorded by the
force/torque sensor beneath the fixture (S), by the robot's joint torques (K), or both;
``difficulty="hard"`` makes it realistic and hard, ``long_log=True`` chains many cycles
into each recording.

Modules: ``common`` (grids, profiles, oscillators), ``snap`` and ``slide`` (the contact
mechanics), ``sensors`` (fixture modes, lever arms, Jacobian, friction, noise), ``hard``
(the hard set's spreads, decoys and label jitter), ``longlog`` (cycles chained into a log),
``dataset``.
"""

from .dataset import simulate

__all__ = ["simulate"]
