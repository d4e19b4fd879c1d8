"""The compiled subproblem handed straight to Clarabel: parameters in, variables out.

cvxpy compiles a DPP problem once into an affine map from its parameter vector to the
data ``(c, A, b)`` of a cone program ``min c'x  s.t.  b - A x in K``. Its per-solve path
(``Problem.solve``) re-applies that map through generic sparse reshapes and unpacks the
answer through its chain of inverse reductions, which on the planner's small SOCPs costs
about as much as Clarabel itself. ``ConeProgram`` keeps the map in the form a re-solve
needs: one sparse product gives the values of A and b in a fixed CSC pattern and one gives
c; Clarabel's solver is updated in place with them; a variable's value is a slice of the
solution vector. The map is cvxpy's own (its ``param_prob``), so the data are exactly
cvxpy's; ``tests/test_planner_cone_program.py`` checks them against ``get_problem_data``.
"""

from __future__ import annotations

from dataclasses import dataclass

import clarabel
import cvxpy as cp
import numpy as np
import scipy.sparse as sp
from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import dims_to_solver_cones

#: Clarabel's statuses that come with a usable point.
SOLVED = ("Solved", "AlmostSolved")


class UnsupportedProgramError(ValueError):
    """cvxpy compiled the problem into something this fast path does not map (a variable
    or parameter replaced by a reduction); the caller solves through cvxpy instead."""


@dataclass(frozen=True)
class ConeSolution:
    """Clarabel's answer: its status name, the primal point, the objective (including
    cvxpy's constant offset), iterations and solver time (s)."""

    status: str
    x: np.ndarray
    cost: float
    iterations: int
    solve_time_s: float

    @property
    def usable(self) -> bool:
        return self.status in SOLVED and bool(np.all(np.isfinite(self.x)))


class ConeProgram:
    """A DPP problem compiled once for Clarabel and re-solved from its parameter values."""

    def __init__(self, problem: cp.Problem) -> None:
        data, _, _ = problem.get_problem_data(cp.CLARABEL)
        try:
            self._map(problem, data)
        except (AttributeError, KeyError, TypeError) as error:  # another cvxpy's internals
            raise UnsupportedProgramError(f"cannot read cvxpy's compiled program ({error!r}); "
                                          "solve through cvxpy") from None
        self._solver: clarabel.DefaultSolver | None = None
        self._settings_key: tuple = ()  # the settings the solver was last given

    def _map(self, problem: cp.Problem, data: dict) -> None:
        """Read the parameter-to-data map out of cvxpy's compiled program."""
        prog = data["param_prob"]
        missing = ([v.name() for v in problem.variables() if v.id not in prog.var_id_to_col]
                   + [p.name() for p in problem.parameters() if p.id not in prog.param_id_to_col])
        if missing or prog.P is not None:
            raise UnsupportedProgramError(f"cvxpy replaced {missing or 'the objective'} while "
                                          "compiling; solve through cvxpy")
        self._columns = [(p, prog.param_id_to_col[p.id], p.size) for p in problem.parameters()]
        self._constant_column = prog.total_param_size  # the parameter vector ends with a 1
        self._var_columns = dict(prog.var_id_to_col)
        self.n = prog.x.size
        self._q = sp.csr_array(prog.q)  # (n + 1) x (params + 1): c and the constant offset
        reduced = prog.reduced_A
        reduced.cache(keep_zeros=True)
        self._values = sp.csr_array(reduced.reduced_mat)  # -> values of [A | b] in CSC order
        indices, indptr, shape = reduced.problem_data_index
        self.m = shape[0]
        # where each value goes: number the stored entries, then cut off b's column
        order = sp.csc_array((np.arange(1.0, len(indices) + 1), indices, indptr), shape=shape)
        a = sp.csc_array(order[:, : self.n])
        a.sort_indices()
        self._a_source = a.data.astype(np.int64) - 1
        self._a_pattern = (a.indices.copy(), a.indptr.copy())
        b = order[:, [self.n]].tocoo()
        self._b_rows, self._b_source = b.row, b.data.astype(np.int64) - 1
        self.cones = dims_to_solver_cones(data["dims"])

    # ------------------------------------------------------------------ data
    def data(self) -> tuple[np.ndarray, float, sp.csc_array, np.ndarray]:
        """``(c, offset, A, b)`` of ``min c'x + offset s.t. b - A x in K`` for the current
        parameter values (cvxpy's convention negated: Clarabel's ``A x + s = b``)."""
        c, offset, a_values, b = self._data_values()
        return c, offset, self._matrix(a_values), b

    def _data_values(self) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
        """As :meth:`data`, with A as its values in the fixed CSC pattern (all a re-solve
        needs)."""
        vector = np.zeros(self._constant_column + 1)
        for parameter, column, size in self._columns:
            if parameter.value is None:
                raise ValueError(f"parameter {parameter.name()} has no value")
            vector[column:column + size] = np.ravel(parameter.value, order="F")
        vector[self._constant_column] = 1.0
        q = self._q @ vector
        values = self._values @ vector
        b = np.zeros(self.m)
        b[self._b_rows] = values[self._b_source]
        return q[: self.n], float(q[self.n]), -values[self._a_source], b

    def _matrix(self, a_values: np.ndarray) -> sp.csc_array:
        return sp.csc_array((a_values, *self._a_pattern), shape=(self.m, self.n))

    # ------------------------------------------------------------------ solve
    def forget_solver(self) -> None:
        """Start the next solve from a fresh Clarabel solver. A solver updated in place
        keeps the equilibration of the problem it was built for, so its answers depend a
        little on what it solved first; forgetting it (as the expert does between
        episodes) makes what follows depend on the parameters only."""
        self._solver = None

    def solve(self, settings: dict) -> ConeSolution:
        """Solve for the current parameter values with these Clarabel settings."""
        c, offset, a_values, b = self._data_values()
        key = tuple(sorted(settings.items()))
        if self._solver is None:
            P = sp.csc_array((self.n, self.n))
            self._solver = clarabel.DefaultSolver(P, c, self._matrix(a_values), b, self.cones,
                                                  _clarabel_settings(settings))
        elif key != self._settings_key:
            self._solver.update(q=c, A=a_values, b=b, settings=_clarabel_settings(settings))
        else:
            self._solver.update(q=c, A=a_values, b=b)
        self._settings_key = key
        result = self._solver.solve()
        x = np.asarray(result.x, dtype=float)
        return ConeSolution(status=str(result.status), x=x, cost=float(result.obj_val) + offset,
                            iterations=int(result.iterations),
                            solve_time_s=float(result.solve_time))

    def value(self, variable: cp.Variable, x: np.ndarray) -> np.ndarray:
        """The value of one of the problem's variables in a solution vector."""
        start = self._var_columns[variable.id]
        return np.reshape(x[start:start + variable.size], variable.shape, order="F")


def _clarabel_settings(settings: dict) -> clarabel.DefaultSettings:
    """Clarabel's settings: quiet, no presolve (it would forbid in-place updates), and
    ``settings`` on top."""
    options = clarabel.DefaultSettings()
    options.verbose = False
    options.presolve_enable = False
    for name, value in settings.items():
        setattr(options, name, value)
    return options
