"""How many units a job can have at most, counted from its spec without building them.

The staged search (S III-F) with C channels and k = min(max_channels, C):

- ``channels``: LS and AdaBoost on every subset of 1..k channels: 2 · Σ_{s=1..k} C(C, s);
- ``npost`` and ``npre``: for each of the 3·k kept candidates (initial training × subset
  size), each sweep value, one unit per classifier of its initial training (1, 1 and 2
  for ``ls``, ``boost``, ``ls+boost``): at most 4 · k · |sweep| each;
- ``svm_coarse``: 3·k candidates × (|primal_P| + |dual_P| · |dual_l|);
- ``svm_refine``: 3·k candidates × (refine_points + dual_refine_points²);
- ``final``: 1.

The RNN search (K II-C): ``rnn_grow`` n_max units, ``rnn_lower`` at most n_max, one final.
Later stages may build fewer (identical units are merged, refined points already
evaluated are skipped): the count is an upper bound that is reached in general.
"""

from __future__ import annotations

from math import comb

from .spec import JobSpec


def channel_stage_units(n_channels: int, max_channels: int) -> int:
    """Units of the channel stage: 2 · Σ_{s=1..k} C(n, s), k = min(max_channels, n)."""
    return 2 * sum(comb(n_channels, s) for s in range(1, min(max_channels, n_channels) + 1))


def max_units(spec: JobSpec, n_channels: int) -> int:
    """The most units a job of ``spec`` on ``n_channels`` channels can build, all stages."""
    s = spec.stages
    if spec.procedure == "rnn":
        return 2 * s.n_max + 1
    k = min(s.max_channels, n_channels)
    candidates = 3 * k
    sweeps = 2 * 4 * k * len(s.sweep)
    coarse = candidates * (len(s.primal_P) + len(s.dual_P) * len(s.dual_l))
    refine = candidates * (s.refine_points + s.dual_refine_points ** 2)
    return channel_stage_units(n_channels, s.max_channels) + sweeps + coarse + refine + 1
