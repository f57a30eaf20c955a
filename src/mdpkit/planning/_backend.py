"""Which Bellman kernels run: numpy for small models, compiled numba from a measured size on.

Both modules, :mod:`mdpkit.planning._numpy` and :mod:`mdpkit.planning._numba`, offer the
same kernels with the same arguments and results; the planners call
``kernels(n_states).<kernel>(...)``, so this module is the one switch.
"""

from __future__ import annotations

import sys
from contextlib import AbstractContextManager, nullcontext
from types import ModuleType

from mdpkit._compile import loading

__all__ = ["COMPILE_MIN_STATES", "compiled", "kernels", "single_thread"]

#: From this many states on, the planners run the numba kernels; below, the numpy ones.
#: Chosen from ``benchmarks/startup.py --threshold``: the size where the numpy path of
#: ``solve(method='auto')`` on a grid world starts to take longer than loading the numba
#: kernels from a warm cache plus their solve (about 0.6 s on one core). Below it no
#: compiler runs, so a small model needs neither numba's import (about 0.4 s) nor, on the
#: first run after install, its compilation (several seconds).
COMPILE_MIN_STATES = 2_000


def compiled(n_states: int) -> bool:
    """Whether a model of ``n_states`` states runs on the compiled (numba) kernels."""
    return n_states >= COMPILE_MIN_STATES


def kernels(n_states: int) -> ModuleType:
    """The kernel module for a model of ``n_states`` states (numba from the threshold on)."""
    if compiled(n_states):
        if "mdpkit.planning._numba" not in sys.modules:
            with loading():  # numba's import is loading the compiler, not work
                from mdpkit.planning import _numba
        from mdpkit.planning import _numba

        return _numba
    from mdpkit.planning import _numpy

    return _numpy


def single_thread(n_states: int) -> AbstractContextManager[None]:
    """Run the enclosed kernels on one thread (numba's pool on one thread; numpy as it is)."""
    if not compiled(n_states):
        return nullcontext()
    from mdpkit.planning._loops import numba_threads

    return numba_threads(1)
