"""The direct cone assembly against the cvxpy specification, and the backends' contract.

Both backends solve the same :class:`ConvexSubproblem`; on random references (perturbed
straight-line guesses with random controls and gear patterns) they must reach the same
optimal value and point within solver tolerance, for the point and footprint models,
the paper's trigger, one to five sections and both trust-region norms.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from park_env.scenes import make_scene
from planner.backend import SubproblemSolver
from planner.conic import RowReach, assemble, binding_rows
from planner.constraints import KeepOutZones, PaperReverseTrigger, WorkspaceBounds, body_points
from planner.constraints.rows import stack_rows
from planner.discretisation import Layout
from planner.model import KinematicCar
from planner.scvx import evaluate
from planner.settings import CostWeights
from planner.solvers import solve_cone
from planner.subproblem import ConvexSubproblem, SubproblemSetup
from planner.warm_start import linear_guess

#: Tight tolerances so that the two formulations' interior-point paths end at the same
#: point, not only at the same value.
TIGHT = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


def random_subproblem(scene: str, sections: int, seed: int, obstacle_form: str = "keepout",
                      trust_norm: str = "l1", radius: float = 0.5,
                      nodes: int | tuple[int, ...] = 8) -> ConvexSubproblem:
    """A subproblem around a random reference in a built-in scene, with ``nodes`` nodes
    in each section (or a count per section)."""
    scenario = make_scene(scene, seed)
    rng = np.random.default_rng(seed)
    layout = Layout(nodes) if isinstance(nodes, tuple) else Layout.uniform(sections, nodes)
    directions = tuple(int(d) for d in rng.choice([-1, 1], sections))
    start, goal = np.array(scenario.start), np.array(scenario.goal)
    guess = linear_guess(layout, start, goal, directions, scenario.vehicle.max_speed)
    X = guess.X + rng.normal(0.0, 0.05, guess.X.shape)
    X[0], X[-1] = start, guess.goal
    gear = np.array(directions)[layout.node_section]
    U = np.stack([rng.uniform(0, 0.5, layout.nodes) * gear,
                  rng.uniform(-0.1, 0.1, layout.nodes)], axis=1)
    setup = SubproblemSetup.for_guess(
        KinematicCar(), layout, scenario.vehicle, scenario.bounds or (-20, -20, 20, 20),
        start, guess.goal, directions, float(np.mean(guess.sigma)), 60.0, CostWeights(),
        trust_norm)  # type: ignore[arg-type]
    X, U = setup.bounds.clip(X, U)
    if obstacle_form == "paper_trigger":
        providers = [WorkspaceBounds(scenario.bounds, body_points(scenario), 0.02),
                     PaperReverseTrigger(margin=0.02)]
    else:
        providers = [KeepOutZones(scenario, 0.02, 3)]
    ev = evaluate(setup, providers, X, U, guess.sigma)
    rows = stack_rows([p.pair_rows(X[setup.point_a], X[setup.point_b]) for p in providers],
                      len(setup.point_a))
    return setup.linearised(X, U, guess.sigma, ev.disc, rows, radius)


def both(sub: ConvexSubproblem):
    """The direct point, cvxpy's point, and cvxpy's compiled problem."""
    from planner.subproblem_cvxpy import CvxpySubproblem

    program, columns = assemble(sub)
    result = solve_cone(program, "clarabel", TIGHT)
    assert result.usable, result.status
    direct = columns.point(result.z, result.cost, result.time_s, result.iterations)
    spec = CvxpySubproblem(sub)
    reference = spec.solve(sub, "clarabel", TIGHT)
    assert not isinstance(reference, str), reference
    return direct, reference, spec


CASES = [
    ("paper_reverse", "keepout"),  # point model, keep-out zones
    ("paper_reverse", "paper_trigger"),  # point model, the paper's trigger and bounds
    ("bay", "keepout"),  # footprint
    ("parallel", "keepout"),  # footprint, kerb-side gap
]


@pytest.mark.parametrize("scene,form", CASES)
@pytest.mark.parametrize("nodes", [(8,), (8,) * 2, (8,) * 3, (8,) * 5, (4, 11, 6)])
@pytest.mark.parametrize("trust_norm", ["l1", "inf"])
def test_direct_assembly_matches_the_cvxpy_specification(scene, form, nodes,
                                                         trust_norm) -> None:
    sub = random_subproblem(scene, len(nodes), seed=len(nodes),
                            obstacle_form=form, trust_norm=trust_norm, nodes=nodes)
    direct, reference, spec = both(sub)
    assert direct.cost == pytest.approx(reference.cost, rel=1e-7, abs=1e-7)
    # the direct point is feasible and optimal in the cvxpy statement of the problem
    for variable, name in ((spec.Xh, "Xh"), (spec.Uh, "Uh"), (spec.sh, "sh"), (spec.nu, "nu"),
                           (spec.buf, "buf")):
        variable.value = getattr(direct, name)
    worst = max(float(np.max(c.violation())) for c in spec.problem.constraints)
    assert worst < 1e-6
    assert spec.problem.objective.value == pytest.approx(reference.cost, rel=1e-7, abs=1e-7)
    if trust_norm == "l1":
        # unique optimum: the points agree to 5e-4 scaled units (5 mm in a 20 m
        # workspace); the l-inf box leaves flat directions, where only the value is unique
        for name in ("Xh", "Uh", "sh", "nu", "buf"):
            np.testing.assert_allclose(getattr(direct, name), getattr(reference, name),
                                       atol=5e-4, err_msg=name)


def test_the_solution_meets_the_subproblem_constraints() -> None:
    """Independent of cvxpy: the direct point satisfies the dynamics, boundary, bound and
    trust-region constraints as stated in ConvexSubproblem."""
    sub = random_subproblem("bay", 3, seed=7)
    program, columns = assemble(sub)
    result = solve_cone(program, "clarabel", TIGHT)
    p = columns.point(result.z, result.cost, result.time_s, result.iterations)
    layout = sub.layout
    k0 = layout.interval_start
    sig = p.sh[layout.interval_section]
    def times(M, v):
        return np.einsum("mij,mj->mi", M, v)

    predicted = (times(sub.A, p.Xh[k0]) + times(sub.Bm, p.Uh[k0]) + times(sub.Bp, p.Uh[k0 + 1])
                 + sub.S * sig[:, None] + sub.z)
    np.testing.assert_allclose(p.Xh[k0 + 1], predicted + p.nu, atol=1e-7)
    np.testing.assert_allclose(p.Xh[0], sub.start, atol=1e-8)
    np.testing.assert_allclose(p.Xh[-1], sub.goal, atol=1e-8)
    assert abs(p.Uh[0, 0]) < 1e-8 and abs(p.Uh[-1, 0]) < 1e-8
    assert np.all(p.Uh >= sub.u_lo - 1e-8) and np.all(p.Uh <= sub.u_hi + 1e-8)
    step = (np.abs(p.Xh - sub.X_ref).sum(1) + np.abs(p.Uh - sub.U_ref).sum(1)
            + np.abs(p.sh - sub.sigma_ref)[layout.node_section])
    assert step.max() <= sub.radius + 1e-7
    poses = np.concatenate([p.Xh[sub.point_a], p.Xh[sub.point_b]], axis=1)
    lhs = np.einsum("qrc,qc->qr", sub.G, poses) + p.buf[:, None]
    assert np.all(lhs >= sub.e - 1e-7)


@pytest.mark.parametrize("solver", ["clarabel", "qoco", "ecos"])
def test_every_solver_reaches_the_same_optimum(solver) -> None:
    sub = random_subproblem("paper_reverse", 3, seed=3)
    reference, _ = SubproblemSolver("direct", "clarabel").solve(sub)
    point, _ = SubproblemSolver("direct", solver).solve(sub)
    assert point.cost == pytest.approx(reference.cost, rel=1e-4)


def test_the_cvxpy_backend_compiles_once_per_shape() -> None:
    solver = SubproblemSolver("cvxpy", "clarabel")
    solver.solve(random_subproblem("paper_reverse", 2, seed=1))
    built = solver.build_s
    assert built > 0
    solver.solve(random_subproblem("paper_reverse", 2, seed=2))  # same shape
    assert solver.build_s == built


def test_importing_the_planner_does_not_import_cvxpy() -> None:
    code = ("import sys; import planner; from planner.cli import main; "
            "assert 'cvxpy' not in sys.modules, 'cvxpy imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_unknown_backend_or_solver_is_refused() -> None:
    with pytest.raises(ValueError, match="backend"):
        SubproblemSolver("magic", "clarabel")
    from planner.settings import PlannerSettings

    with pytest.raises(ValueError, match="solver"):
        PlannerSettings(solver="gurobi")  # type: ignore[arg-type]


def subproblems_of(settings, scene: str, seed: int) -> list[ConvexSubproblem]:
    """Every subproblem a plan of the scene solves with ``settings`` (at least one)."""
    from planner import Planner

    seen = []
    original = SubproblemSolver.solve

    def spy(self, sub):
        seen.append(sub)
        return original(self, sub)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(SubproblemSolver, "solve", spy)
        Planner(settings).plan(make_scene(scene, seed))
    assert seen
    return seen


@pytest.mark.parametrize("trust_norm", ["l1", "inf"])
def test_pruning_rows_the_trust_region_keeps_from_binding_is_exact(trust_norm) -> None:
    """On every subproblem of a real plan, the program without the rows that cannot bind
    has the optimum of the program with all rows."""
    import dataclasses

    from planner import PlannerSettings

    seen = subproblems_of(PlannerSettings(trust_norm=trust_norm), "bay", 4)
    smaller = fewer_path_rows = 0
    for sub in seen:
        pruned, _ = assemble(sub)
        unpruned = dataclasses.replace(sub, prune=False)
        full, _ = assemble(unpruned)
        smaller += pruned.dims.nonneg < full.dims.nonneg
        kept = binding_rows(sub)
        assert kept.dtype == bool and binding_rows(unpruned).all()
        fewer_path_rows += np.count_nonzero(kept) < kept.size
        a, b = solve_cone(pruned, "clarabel", TIGHT), solve_cone(full, "clarabel", TIGHT)
        assert a.usable and b.usable
        assert a.cost == pytest.approx(b.cost, rel=1e-6, abs=1e-7)
    assert fewer_path_rows > 0  # the path rows themselves are pruned, not only the bounds
    if trust_norm == "l1":  # the l-inf box reaches further: fewer rows can be left out
        assert smaller == len(seen)


@pytest.mark.parametrize("first_pass", ["nearest", "none"])
def test_lazy_path_rows_reach_the_optimum_with_every_row(monkeypatch, first_pass) -> None:
    """On every subproblem of a real plan, solving first with the rows nearest to binding
    and again with those the answer breaks reaches the optimum of the program with every
    row that can bind, and its point breaks none of them. ``"none"``: the first pass has
    no path rows at all, so that later passes run. Tight tolerances: at the loose ones
    the plans use, two programs with the same optimum can return points whose costs
    differ by far more than the duality gap (the virtual control's large weight on
    defects within the feasibility tolerance)."""
    import planner.backend as backend
    from planner import PlannerSettings
    from planner.conic import broken_rows

    seen = subproblems_of(PlannerSettings(lazy_rows=False), "bay", 5)
    if first_pass == "none":
        binding = RowReach.binding
        monkeypatch.setattr(RowReach, "binding", lambda self, share=1.0: binding(
            self, share) & (share >= 1.0))
    monkeypatch.setitem(backend.TOLERANCES, "clarabel", TIGHT)
    monkeypatch.setitem(backend.FAST, "clarabel", {})
    passes = []
    original_assemble = backend.assemble

    def counted(sub, rows=None):
        passes.append(np.count_nonzero(rows))
        return original_assemble(sub, rows)

    monkeypatch.setattr(backend, "assemble", counted)
    resolved = 0
    for sub in seen:
        passes.clear()
        lazy, _ = SubproblemSolver(lazy_rows=True).solve(sub)
        resolved += len(passes) > 1
        assert passes == sorted(passes)  # every pass adds rows
        passes.clear()
        eager, _ = SubproblemSolver(lazy_rows=False).solve(sub)
        assert passes == [np.count_nonzero(binding_rows(sub))]
        assert lazy.cost == pytest.approx(eager.cost, rel=1e-6, abs=1e-7)
        assert not np.any(binding_rows(sub) & broken_rows(sub, lazy, 1e-6))
    if first_pass == "none":
        assert resolved > 0
