"""The guidance's per-tick arithmetic as one table of plain functions: the kernels.

A kernel takes arrays and numbers, never an object, and returns arrays and numbers: it is
written in the subset of numpy that a compiler of numpy code accepts (no ``None`` rebound to
an array, no f-strings, no ``np.asarray(x, dtype)``; ``None`` only as an argument that selects
a branch, as ``hxx`` does on straight paths). The classes of ``guidance`` keep the state and
call their kernel through this table, so the table decides how the arithmetic runs:

* ``NUMPY`` (the default): the functions themselves, the reference every test holds;
* a table of the same functions compiled, which ``sim.compiled`` builds with numba for the
  batch simulator and sweeps (no second copy of the maths: the compiler reads these very
  functions; ``guidance`` never imports a compiler).

Which kernel does what (paper labels in each function's docstring):

* ``capped_k_a``, ``capped_exact``: ``amplitude`` (``A_i``, or the exact inverse of the
  elliptic average by ``np.interp`` in ``EXACT_TABLE``, and the cap);
* ``steer``: ``gvf.steer``: the amplitude filter (``oscillation.filter_step``), gamma
  (``oscillation.oscillation``: ``gamma_eq``, ``dotgamma``) and the turn rate
  (``gvf.turn_rate_kernel``: ``gvf``, ``heading_controller``), one call;
* ``window_update``: ``averaging.window_update`` (``eq: dot_bar_x``);
* ``paper_desired``: ``consensus.paper_desired`` (``x_consensus``, ``eq: dot_x_d``);
* ``rearmost_desired``: ``consensus.rearmost_desired`` (this product's law), with the
  per-drone minima over neighbour entries ``graph.owner_argmin`` and ``owner_min``
  (``np.minimum.reduceat``), which a compiled table replaces by their loop twins
  (``COMPILED_TWINS``: numba has no ``ufunc.reduceat``; a test holds each pair equal).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

from guidance.amplitude import capped_exact, capped_k_a
from guidance.averaging import window_update
from guidance.consensus import paper_desired, rearmost_desired
from guidance.graph import argmin_by_owner, min_by_owner, owner_argmin, owner_min
from guidance.gvf import steer


class Kernels(NamedTuple):
    """One implementation of each kernel (module docstring)."""

    capped_k_a: Callable
    capped_exact: Callable
    steer: Callable
    window_update: Callable
    paper_desired: Callable
    rearmost_desired: Callable
    name: str = "numpy"


NUMPY = Kernels(capped_k_a, capped_exact, steer, window_update, paper_desired, rearmost_desired)
# helpers a compiler runs in place of the numpy ones (numba has no ufunc.reduceat): the same
# result by one loop over the entries (tests hold each pair equal)
COMPILED_TWINS = {owner_argmin: argmin_by_owner, owner_min: min_by_owner}
