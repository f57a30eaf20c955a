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

__all__ = ["COMPILE_MIN_STATES", "backend_name", "compiled", "kernels", "single_thread"]

#: From this many states on, the planners run the numba kernels; below, the numpy ones.
#: Measured with ``benchmarks/startup.py --threshold`` on grid worlds (gamma = 0.99, one
#: core, load average about 8): at 1,024 states every planner on the numpy kernels took less
#: than a fresh interpreter needs to load numba and the kernels from a warm cache (3.3 s
#: there) plus the compiled solve (slowest, Gauss-Seidel's state-by-state Python sweeps:
#: 1.4 s; modified policy iteration 0.5 s); at 1,521 states Gauss-Seidel took 5.0 s. Below
#: the threshold no compiler runs: neither numba's import nor, on the first run after
#: install, its compilation (several seconds).
COMPILE_MIN_STATES = 1_000


def compiled(n_states: int) -> bool:
    """Whether a model of ``n_states`` states runs on the compiled (numba) kernels."""
    return n_states >= COMPILE_MIN_STATES


def backend_name(n_states: int) -> str:
    """``"numba"`` or ``"numpy"``: the kernels a model of ``n_states`` states runs on."""
    return "numba" if compiled(n_states) else "numpy"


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
