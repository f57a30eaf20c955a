"""The pieces that need no second rank: partition, grid descriptions, validation."""

from __future__ import annotations

import json

import numpy as np
import pytest

import mdpkit
from mdpkit.distributed.partition import block_offsets
from mdpkit.errors import ParseError, ValidationError


def test_block_offsets():  # type: ignore[no-untyped-def]
    """Even and explicit block sizes; a rank without a state is refused."""
    assert block_offsets(10, 3).tolist() == [0, 4, 7, 10]
    assert block_offsets(3, 3).tolist() == [0, 1, 2, 3]
    assert block_offsets(5, 2, counts=[4, 1]).tolist() == [0, 4, 5]
    with pytest.raises(ValidationError, match="2 states cannot be split over 3 ranks"):
        block_offsets(2, 3)
    with pytest.raises(ValidationError, match="summing to n_states = 5, got \\[3, 1\\]"):
        block_offsets(5, 2, counts=[3, 1])
    with pytest.raises(ValidationError, match="counts\\[1\\] must be an integer >= 1, got 0"):
        block_offsets(5, 2, counts=[5, 0])


def test_read_grid_description(tmp_path):  # type: ignore[no-untyped-def]
    """Grid description files: keys, defaults and the errors naming the file."""
    from mdpkit.distributed import read_grid_description

    f = tmp_path / "g.json"
    f.write_text(json.dumps({"layout": ["..", ".G"], "slip": 0.1, "fail": 0.25}))
    assert read_grid_description(f) == {"layout": ["..", ".G"], "slip": 0.1, "fail": 0.25}
    f.write_text(json.dumps({"layout": ["..", ".G"], "noise": 0.1}))
    with pytest.raises(ParseError, match="unknown key 'noise'; valid keys: layout, success"):
        read_grid_description(f)
    f.write_text(json.dumps({"gamma": 0.9}))
    with pytest.raises(ParseError, match="JSON object with a 'layout' list"):
        read_grid_description(f)
    f.write_text(json.dumps({"layout": "..G"}))
    with pytest.raises(ParseError, match="'layout' must be a list of strings"):
        read_grid_description(f)
    with pytest.raises(ParseError, match="not a readable grid description"):
        read_grid_description(tmp_path / "missing.json")


def test_single_rank_in_process():  # type: ignore[no-untyped-def]
    """With one rank (MPI singleton) the solvers run in this process and agree exactly."""
    pytest.importorskip("mpi4py", reason="mpi4py is not installed")
    from mdpkit import distributed as dist

    m = mdpkit.worlds.lab("hard_obstacle")
    block = dist.from_grid(mdpkit.worlds.LAYOUTS["hard_obstacle"])
    sol = dist.gather_solution(dist.value_iteration(block), block.comm)
    ref = mdpkit.value_iteration(m)
    assert sol is not None
    np.testing.assert_array_equal(sol.V, ref.V)
    np.testing.assert_array_equal(sol.policy, ref.policy)
    assert (sol.iterations, sol.error_bound, sol.sweeps) == (
        ref.iterations,
        ref.error_bound,
        ref.sweeps,
    )
    with pytest.raises(ValidationError, match="exchange must be one of auto, halo, allgather"):
        dist.value_iteration(block, exchange="ring")
    with pytest.raises(ValidationError, match="V0 must have shape \\(15,\\)"):
        dist.value_iteration(block, V0=np.zeros(3))
    with pytest.raises(ValidationError, match="block must be a mdpkit.distributed.Block"):
        dist.value_iteration(m)  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="method 'pi' is not available distributed"):
        dist.solve(block, "pi")
    with pytest.raises(ValidationError, match="n_eval must be an integer >= 0"):
        dist.modified_policy_iteration(block, n_eval=-1)
    with pytest.warns(mdpkit.ConvergenceWarning, match="stopped by max_iter=3"):
        part = dist.value_iteration(block, max_iter=3)
    assert not part.converged and part.iterations == 3
    stops = []
    with pytest.warns(mdpkit.ConvergenceWarning, match="stopped by the callback") as seen:
        part = dist.value_iteration(block, callback=lambda info: stops.append(info) or True)
    assert seen[0].filename == __file__
    assert len(stops) == 1 and stops[0].value is None and not part.converged


def test_rows_validation_names_global_states():  # type: ignore[no-untyped-def]
    """Bad rows from a callback are refused with the global state in the message."""
    pytest.importorskip("mpi4py", reason="mpi4py is not installed")
    import scipy.sparse as sp

    from mdpkit import distributed as dist

    def rows(start, stop):  # type: ignore[no-untyped-def]
        P = sp.lil_array((2 * (stop - start), 4))
        P[:, 0] = 1.0
        P[3, 0] = -0.5
        P[3, 1] = 1.5
        return sp.csr_array(P), np.zeros((stop - start, 2))

    with pytest.raises(ValidationError, match=r"P\[1, 1, 0\] is -0.5, expected >= 0"):
        dist.from_rows(rows, 4, 2, 0.9)
    with pytest.raises(ValidationError, match="rows must be callable"):
        dist.from_rows(3, 4, 2, 0.9)  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="must return \\(P_block, r_block\\)"):
        dist.from_rows(lambda a, b: None, 4, 2, 0.9)
