"""A safe OpenMP wait policy for the package's users, set before torch or numba start their
thread pools.

OpenMP's default policy lets a worker thread spin (busy-wait) for a while after each parallel
region instead of sleeping. For the solver's many small parallel calls (hundreds of tiny
batched Cholesky factorizations per iteration) that spinning competes with the work itself
for the cores, and on a loaded or shared machine it makes batched solves many times slower.

So ``import rhddp`` (and so any ``import rhddp.<module>``, which imports the package first)
sets ``OMP_WAIT_POLICY=PASSIVE`` in ``os.environ`` unless the user has set the variable to
anything: ``ACTIVE`` or a value of their own is kept. :mod:`rhddp` imports this module before
anything else, so that torch's OpenMP runtime, which reads the variable once when it starts
(at ``import torch``), finds it.

A process that imported torch (or another OpenMP library, e.g. numba's OpenMP threading layer)
*before* rhddp has already started its runtime with the policy it found then: setting the
variable afterwards does not change it. Such a script should import rhddp first, or set
``OMP_WAIT_POLICY=PASSIVE`` in its environment (the Makefile does for ``make`` targets).
"""

from __future__ import annotations

import os

#: The policy set for users who have not chosen one.
DEFAULT_WAIT_POLICY = "PASSIVE"

os.environ.setdefault("OMP_WAIT_POLICY", DEFAULT_WAIT_POLICY)
