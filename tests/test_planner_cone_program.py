"""The direct Clarabel path gives exactly cvxpy's cone program and cvxpy's answer."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from planner.cone_program import ConeProgram, UnsupportedProgramError
from planner.subproblem import ConvexSubproblem, Structure


def random_parameters(problem: cp.Problem, seed: int) -> None:
    rng = np.random.default_rng(seed)
    for parameter in problem.parameters():
        if parameter.is_nonneg():
            parameter.value = rng.uniform(0.1, 1.0, size=parameter.shape)
        else:
            parameter.value = rng.normal(size=parameter.shape)


@pytest.fixture(scope="module")
def subproblem() -> ConvexSubproblem:
    return ConvexSubproblem(Structure(sections=2, nodes_per_section=4, rows_per_node=2,
                                      steer_continuous=False, solver="clarabel"))


@pytest.mark.parametrize("seed", [0, 1])
def test_data_equal_cvxpy_problem_data(subproblem, seed) -> None:
    random_parameters(subproblem.problem, seed)
    c, _, A, b = subproblem.program.data()
    data, _, _ = subproblem.problem.get_problem_data(cp.CLARABEL)
    np.testing.assert_allclose(c, data["c"], atol=1e-12)
    np.testing.assert_allclose(A.toarray(), data["A"].toarray(), atol=1e-12)
    np.testing.assert_allclose(b, data["b"], atol=1e-12)
    assert A.has_sorted_indices


def small_problem() -> tuple[cp.Problem, cp.Variable, cp.Parameter]:
    """A tiny SOCP with a parameter in the matrix, the bound and the cost, and a
    constant in the cost (cvxpy's offset)."""
    x = cp.Variable(3, name="x")
    a = cp.Parameter(3, name="a")
    r = cp.Parameter(nonneg=True, name="r")
    problem = cp.Problem(cp.Minimize(a @ x + cp.norm(x - 1, 2) + 2.0),
                         [cp.sum(cp.abs(x)) <= r, cp.multiply(a, x) >= -1])
    return problem, x, a, r


def test_solution_and_cost_equal_cvxpy() -> None:
    problem, x, a, r = small_problem()
    program = ConeProgram(problem)
    for seed in range(3):
        rng = np.random.default_rng(seed)
        a.value, r.value = rng.normal(size=3), rng.uniform(1.0, 3.0)
        ours = program.solve({})
        problem.solve(solver=cp.CLARABEL)
        assert ours.usable and ours.status == "Solved"
        assert ours.cost == pytest.approx(problem.value, rel=1e-6, abs=1e-6)
        np.testing.assert_allclose(program.value(x, ours.x), x.value, atol=1e-5)


def test_a_fresh_solver_gives_the_same_answer_as_the_first() -> None:
    problem, x, a, r = small_problem()
    program = ConeProgram(problem)
    a.value, r.value = np.array([0.5, -1.0, 0.2]), 2.0
    first = program.solve({}).x
    a.value = np.array([-2.0, 3.0, 1.0])
    program.solve({})  # the solver is now updated in place and keeps the first scaling
    a.value = np.array([0.5, -1.0, 0.2])
    program.forget_solver()
    np.testing.assert_array_equal(program.solve({}).x, first)


def test_unset_parameter_is_a_clear_error() -> None:
    problem, *_ = small_problem()
    with pytest.raises(ValueError, match="has no value"):
        ConeProgram(problem).solve({})


def test_a_variable_cvxpy_replaces_is_refused() -> None:
    x = cp.Variable(2, nonneg=True)  # CvxAttr2Constr swaps in a new variable
    p = cp.Parameter(2)
    with pytest.raises(UnsupportedProgramError, match="replaced"):
        ConeProgram(cp.Problem(cp.Minimize(p @ x), [cp.sum(x) <= 1]))
