"""Result types of the learners: :class:`Estimate` and its :class:`History`."""

from __future__ import annotations

from dataclasses import dataclass

import scipy.sparse as sp

from mdpkit._result import freeze
from mdpkit._typing import BoolArray, FloatArray, IntArray

__all__ = ["Estimate", "History", "Transitions"]


@dataclass(frozen=True)
class History:
    """The learning curve: the estimate or its error at checkpoints.

    Attributes
    ----------
    steps : (K,) int array
        Samples processed at each checkpoint (increasing; the last is ``n_steps``).
    error : (K,) float array or None
        ``max |estimate - reference|`` at each checkpoint, when a ``reference`` was given.
    estimates : (K, S) or (K, S, A) float array or None
        Copies of ``V`` (TD) or ``Q`` (Q-learning, RTDP) at each checkpoint, when no
        ``reference`` was given.
    p_row_error : (K,) float array or None
        RTDP only: ``max |sum_y P_hat[x, a, y] - 1|`` over all pairs at each checkpoint.
    """

    steps: IntArray
    error: FloatArray | None = None
    estimates: FloatArray | None = None
    p_row_error: FloatArray | None = None

    def __post_init__(self) -> None:
        """Check the fields (or make the arrays read-only) once, at construction."""
        freeze(self)

    def __len__(self) -> int:
        """Return the number of entries."""
        return int(self.steps.shape[0])


@dataclass(frozen=True)
class Estimate:
    r"""What a learner returns. Fields that do not apply to an algorithm are ``None``.

    It follows the result protocol (:class:`mdpkit.Result`): ``method``, ``converged``,
    ``message``, ``iterations``, ``seconds``. Every array is read-only.

    Attributes
    ----------
    method : str
        ``"td0"``, ``"td_lambda"``, ``"q_learning"`` or ``"rtdp"`` (also readable as
        ``algorithm``).
    V : (S,) float array
        TD: the estimate of :math:`V^\\pi`. Q-learning, RTDP: :math:`\\max_a Q(x, a)`.
    Q : (S, A) float array or None
        Q-learning, RTDP: the estimate of :math:`Q^*`.
    policy : (S,) int array or None
        Q-learning, RTDP: greedy actions of ``Q``, ties toward the lowest index.
    P : scipy.sparse.csr_array (S*A, S) or None
        RTDP: the estimated transition model, row ``x*A + a``; every row sums to 1 (a pair
        never visited keeps the initial self-loop ``P_hat[x, a, x] = 1``).
    r : (S, A) float array or None
        RTDP: the estimated reward (0 for pairs never visited).
    visits : (S, A) int array
        How often each state-action pair was sampled.
    history : History
        The learning curve.
    n_steps : int
        Samples (= updates) processed.
    seconds : float
        Wall-clock time of the run.
    converged : bool
        A learner has no stopping test: ``True`` when all ``n_steps`` samples requested were
        processed, ``False`` when the callback stopped the run first (a
        :class:`~mdpkit.ConvergenceWarning` then says so).
    message : str
        How the run ended.
    iterations : int
        Samples processed, the same as ``n_steps``.
    """

    method: str
    V: FloatArray
    Q: FloatArray | None
    policy: IntArray | None
    P: sp.csr_array | None
    r: FloatArray | None
    visits: IntArray
    history: History
    n_steps: int
    seconds: float
    converged: bool = True
    message: str = ""
    iterations: int = 0

    def __post_init__(self) -> None:
        """Check the fields (or make the arrays read-only) once, at construction."""
        freeze(self)
        if self.P is not None:
            for a in (self.P.data, self.P.indices, self.P.indptr):
                a.flags.writeable = False

    @property
    def algorithm(self) -> str:
        """The same as :attr:`method` (the name used before the result protocol)."""
        return self.method

    @property
    def updates_per_second(self) -> float:
        """``n_steps / seconds``."""
        return self.n_steps / self.seconds if self.seconds > 0 else float("inf")


@dataclass(frozen=True)
class Transitions:
    """A batch of sampled transitions ``(x, a, reward, y)``, in sampling order.

    Attributes
    ----------
    x, a, y : (n,) int arrays
        State, action and sampled next state of each transition.
    reward : (n,) float array
        ``r[x, a]``.
    restart : (n,) bool array
        Whether ``x`` was drawn from the start distribution (first step of an episode)
        rather than being the previous transition's ``y``.
    """

    x: IntArray
    a: IntArray
    reward: FloatArray
    y: IntArray
    restart: BoolArray

    def __post_init__(self) -> None:
        """Check the fields (or make the arrays read-only) once, at construction."""
        freeze(self)

    def __len__(self) -> int:
        """Return the number of entries."""
        return int(self.x.shape[0])
