"""SARSOP's alpha-vector policy files (``.policy``, XML) read and written.

The format, as SARSOP's ``pomdpsol`` writes it and its simulator reads it::

    <Policy version="0.1" type="value" model="...">
    <AlphaVector vectorLength="Y" numObsValue="X" numVectors="K">
    <Vector action="a" obsValue="x">v_0 v_1 ... v_{Y-1} </Vector>
    ...
    </AlphaVector> </Policy>

Each vector is over the ``Y`` hidden states of one value ``x`` of the fully observed state
factor (``obsValue``); a model without one has ``numObsValue="1"`` and every ``obsValue``
0, with vectors over all the states. ``<SparseVector>`` elements (``<Entry>index
value</Entry>`` children, missing entries 0) are read too. The file is read with the same
hardened, incremental XML parser as :func:`mdpkit.io.read_pomdpx`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mdpkit._util import atomic_write_text, open_input
from mdpkit._validate import path as check_path
from mdpkit.errors import ValidationError
from mdpkit.io.pomdpx import _Fail, xml_events
from mdpkit.model import POMDP, Factor

if TYPE_CHECKING:
    from mdpkit.pomdp.rules import AlphaVectorPolicy

__all__ = ["read_policy", "write_policy"]


def _as_policy(obj: Any) -> AlphaVectorPolicy:
    """The alpha-vector policy of a solution (its ``rule``) or the policy itself."""
    from mdpkit.pomdp.rules import AlphaVectorPolicy

    rule = obj if isinstance(obj, AlphaVectorPolicy) else getattr(obj, "rule", None)
    if not isinstance(rule, AlphaVectorPolicy):
        raise ValidationError(
            "write_policy needs an AlphaVectorPolicy or a solution with one as .rule "
            f"(solve_pomdp's result), got {type(obj).__name__}"
        )
    return rule


def write_policy(solution: Any, path: str | os.PathLike[str], *, model_name: str = "") -> Path:
    """Write the alpha vectors of a solution (or policy) as a SARSOP ``.policy`` file.

    A flat policy is written with ``numObsValue="1"`` and ``obsValue="0"``; a factored one
    (:class:`~mdpkit.pomdp.AlphaVectorPolicy` with ``observed`` and ``factor``) with
    ``vectorLength`` the factor's ``Y``, ``numObsValue`` its ``X`` and each vector's
    ``obsValue`` its observed value. Numbers are written with ``repr``, so
    :func:`read_policy` gives back the same vectors bit for bit. The file is written
    atomically.

    Parameters
    ----------
    solution : POMDPSolution or AlphaVectorPolicy
        :func:`mdpkit.solve_pomdp`'s result (its ``rule`` is written) or a policy.
    path : str or path-like
    model_name : str, optional
        The ``model`` attribute of ``<Policy>`` (SARSOP puts the model file's name there).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ValidationError
        If ``solution`` carries no alpha-vector policy.

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np
    >>> from mdpkit.pomdp import AlphaVectorPolicy
    >>> pol = AlphaVectorPolicy(np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([0, 1]))
    >>> with tempfile.TemporaryDirectory() as d:
    ...     back = read_policy(write_policy(pol, pathlib.Path(d) / "p.policy"))
    >>> back.alphas.tolist(), back.actions.tolist()
    ([[1.0, 0.0], [0.0, 1.0]], [0, 1])
    """
    pol = _as_policy(solution)
    check_path(path, "path")
    K, L = pol.alphas.shape
    if pol.factor is None or pol.observed is None:
        n_obs, obs = 1, np.zeros(K, dtype=np.int64)
    else:
        n_obs, obs = pol.factor.n_x, pol.observed
    name = str(model_name).replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;")
    lines = [
        '<?xml version="1.0" encoding="ISO-8859-1"?>',
        f'<Policy version="0.1" type="value" model="{name}" '
        'xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
        'xsi:noNamespaceSchemaLocation="policyx.xsd">',
        f'<AlphaVector vectorLength="{L}" numObsValue="{n_obs}" numVectors="{K}">',
    ]
    for k in range(K):
        numbers = " ".join(repr(v) for v in pol.alphas[k].tolist())
        lines.append(
            f'<Vector action="{int(pol.actions[k])}" obsValue="{int(obs[k])}">{numbers} </Vector>'
        )
    lines.append("</AlphaVector> </Policy>")
    return atomic_write_text(path, "\n".join(lines) + "\n")


def _count(fail: _Fail, elem: Any, attr: str, line: int, minimum: int = 0) -> int:
    text = elem.get(attr)
    if text is None:
        raise fail(line, f"<{elem.tag}> needs the attribute {attr}")
    try:
        value = int(text)
    except ValueError:
        value = minimum - 1
    if value < minimum:
        raise fail(line, f"<{elem.tag}> {attr}={text!r}, expected an integer >= {minimum}")
    return value


def read_policy(path: str | os.PathLike[str], *, model: POMDP | None = None) -> AlphaVectorPolicy:
    """Read a SARSOP ``.policy`` file as an :class:`~mdpkit.pomdp.AlphaVectorPolicy`.

    ``policy.value(b)`` is then ``max_k b . alpha_k`` over the vectors of the belief's
    observed value, SARSOP's lower bound at ``b``, and ``policy.action(b)`` the action of
    the best vector. Which states the vectors are over:

    - with ``model`` given: that model's states; a model with an observed factor
      (:attr:`~mdpkit.POMDP.observed`) takes vectors over its ``Y`` with ``obsValue`` its
      ``x`` (or, from a file with one observed value, flat vectors over its ``S`` states),
      one without takes vectors over its ``S`` states;
    - without ``model``: a file with ``numObsValue="1"`` gives a flat policy over
      ``vectorLength`` states; one with ``X > 1`` observed values a factored policy over
      ``X * vectorLength`` states ordered ``s = x * vectorLength + y``, the order in which
      :func:`~mdpkit.io.read_pomdpx` lays out a POMDPX file's states (SARSOP's own).

    Parameters
    ----------
    path : str or path-like
    model : POMDP, optional
        The model the policy was computed for; its sizes are checked against the file.

    Returns
    -------
    AlphaVectorPolicy

    Raises
    ------
    ParseError
        With ``path:line:`` and the element at fault (a missing attribute, a vector of the
        wrong length, an ``obsValue`` out of range, malformed or refused XML).
    """
    if model is not None and not isinstance(model, POMDP):
        raise ValidationError(f"model must be an mdpkit.POMDP, got {type(model).__name__}")
    file, name = open_input(path)
    fail = _Fail(name)
    vectors: list[np.ndarray] = []
    actions: list[int] = []
    observed: list[int] = []
    length = n_obs = n_vectors = -1
    header_line = 0
    stack: list[str] = []
    entries: list[tuple[str, int]] = []
    with file:
        for event, elem, line in xml_events(file, fail):
            tag = elem.tag
            if event == "start":
                parent = stack[-1] if stack else None
                expected = {
                    None: ("Policy",),
                    "Policy": ("AlphaVector",),
                    "AlphaVector": ("Vector", "SparseVector"),
                    "SparseVector": ("Entry",),
                }.get(parent, ())
                if tag not in expected:
                    raise fail(line, f"unexpected element <{tag}> in <{parent or 'the file'}>")
                if tag == "Policy" and elem.get("type", "value") != "value":
                    raise fail(line, f'<Policy type="{elem.get("type")}">: only "value" policies')
                if tag == "AlphaVector":
                    if length >= 0:
                        raise fail(line, "a second <AlphaVector>")
                    length = _count(fail, elem, "vectorLength", line, 1)
                    n_obs = _count(fail, elem, "numObsValue", line, 1)
                    n_vectors = _count(fail, elem, "numVectors", line, 0)
                    header_line = line
                if tag in ("Vector", "SparseVector"):
                    actions.append(_count(fail, elem, "action", line))
                    x = _count(fail, elem, "obsValue", line)
                    if x >= n_obs:
                        raise fail(line, f"<{tag}> obsValue={x}, expected < numObsValue={n_obs}")
                    observed.append(x)
                    entries = []
                stack.append(tag)
                continue
            stack.pop()
            if tag == "Entry":
                entries.append((elem.text or "", line))
            elif tag == "Vector":
                vectors.append(_numbers(fail, elem.text or "", length, line))
                elem.clear()
            elif tag == "SparseVector":
                vectors.append(_sparse(fail, entries, length))
                elem.clear()
    if length < 0:
        raise fail(None, "no <AlphaVector>")
    if len(vectors) != n_vectors:
        raise fail(header_line, f"numVectors={n_vectors}, but the file has {len(vectors)}")
    if not vectors:
        raise fail(header_line, "the policy has no vectors")
    return _policy(fail, np.array(vectors), np.array(actions), np.array(observed), n_obs, model)


def _numbers(fail: _Fail, text: str, length: int, line: int) -> np.ndarray:
    words = text.split()
    if len(words) != length:
        raise fail(line, f"<Vector> has {len(words)} numbers, expected vectorLength={length}")
    try:
        v = np.array(words, dtype=np.float64)
    except ValueError:
        raise fail(line, "<Vector>: expected numbers") from None
    if not np.isfinite(v).all():
        raise fail(line, f"<Vector>: {words[int(np.argmin(np.isfinite(v)))]!r} is not finite")
    return v


def _sparse(fail: _Fail, entries: list[tuple[str, int]], length: int) -> np.ndarray:
    v = np.zeros(length)
    for text, line in entries:
        words = text.split()
        try:
            i, value = int(words[0]), float(words[1])
        except (ValueError, IndexError):
            i, value = -1, 0.0
        if len(words) != 2 or not 0 <= i < length or not np.isfinite(value):
            raise fail(line, f"<Entry> {text.strip()!r}: expected 'index value', index < {length}")
        v[i] = value
    return v


def _policy(
    fail: _Fail,
    alphas: np.ndarray,
    actions: np.ndarray,
    observed: np.ndarray,
    n_obs: int,
    model: POMDP | None,
) -> AlphaVectorPolicy:
    from mdpkit.pomdp.rules import AlphaVectorPolicy

    L = alphas.shape[1]
    if model is not None:
        A = model.n_actions
        if actions.max() >= A:
            raise fail(None, f"action {int(actions.max())} is out of range for the model's {A}")
        f = model.factor
        if f is None or (n_obs == 1 and L == model.n_states and L != f.n_y):
            if L != model.n_states or n_obs != 1:
                raise fail(
                    None,
                    f"vectorLength={L}, numObsValue={n_obs} do not fit the model "
                    f"({model.n_states} states, no observed factor)",
                )
            return AlphaVectorPolicy(alphas, actions)
        if L != f.n_y or n_obs > f.n_x:
            raise fail(
                None,
                f"vectorLength={L}, numObsValue={n_obs} do not fit the model's observed "
                f"factor (Y = {f.n_y}, X = {f.n_x})",
            )
        return AlphaVectorPolicy(alphas, actions, observed, f)
    if n_obs == 1:
        return AlphaVectorPolicy(alphas, actions)
    factor = Factor.of(np.arange(n_obs * L, dtype=np.int64) // L)
    return AlphaVectorPolicy(alphas, actions, observed, factor)
