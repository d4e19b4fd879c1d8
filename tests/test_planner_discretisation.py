"""First-order-hold discretisation and the car model's Jacobians.

The reference for every check is an independent fine integration (scipy's DOP853) of
the same first-order-hold controls: ``u(tau) = (1 - lam) u_k + lam u_{k+1}`` on each
interval, ``x' = sigma * f(x, u)`` in normalised time.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from planner.discretisation import Layout, propagate
from planner.discretisation import discretise as discretise_model
from planner.model import KinematicCar, RateLimitedCar

CAR = KinematicCar()
dynamics, jacobians = CAR.dynamics, CAR.jacobians


def discretise(layout: Layout, X, U, sigma, substeps: int = 4):
    return discretise_model(CAR, layout, X, U, sigma, substeps)


def rollout(layout: Layout, start, U, sigma, step_m: float) -> np.ndarray:
    """The car's dense rollout as rows ``[t, x, y, heading, v, kappa, section]``."""
    samples = CAR.rollout(layout, start, U, sigma, step_m)
    return np.column_stack([samples.t, samples.states, samples.controls, samples.section])

SECTIONS, K = 3, 12


def random_reference(rng: np.random.Generator, sections: int = SECTIONS, nodes: int = K,
                     max_speed: float = 1.0, max_curvature: float = 1.0,
                     layout: Layout | None = None):
    """Random states, FOH controls and section durations of a plausible manoeuvre.

    Speeds and curvatures within the limits, durations so that one interval covers at
    most ~0.6 m and ~0.6 rad, as in the planner's use.
    """
    given = layout
    layout = layout or Layout.uniform(sections, nodes)
    N, sections = layout.nodes, layout.sections
    X = np.column_stack([rng.uniform(-5, 5, N), rng.uniform(-5, 5, N),
                         rng.uniform(-np.pi, np.pi, N)])
    U = np.column_stack([rng.uniform(-max_speed, max_speed, N),
                         rng.uniform(-max_curvature, max_curvature, N)])
    sigma = rng.uniform(1.0, 6.0, sections)
    if given is not None:  # as long an interval as a section of K nodes has
        sigma *= (np.array(layout.section_nodes) - 1) / (K - 1)
    return layout, X, U, sigma


def fine_end(x0: np.ndarray, u0: np.ndarray, u1: np.ndarray, sigma: float, dtau: float,
             rtol: float = 1e-12) -> np.ndarray:
    """End state of one interval under FOH controls, by a tight adaptive integration."""

    def rhs(tau, x):
        lam = tau / dtau
        u = (1.0 - lam) * u0 + lam * u1
        return sigma * dynamics(x[None], u[None])[0]

    sol = solve_ivp(rhs, (0.0, dtau), np.asarray(x0, dtype=float), method="DOP853",
                    rtol=rtol, atol=rtol)
    assert sol.success
    return sol.y[:, -1]


def fine_propagation(layout: Layout, X, U, sigma) -> np.ndarray:
    return np.array([
        fine_end(X[k], U[k], U[k + 1], sigma[s], 1.0 / n)
        for k, s, n in zip(layout.interval_start, layout.interval_section,
                           layout.intervals_in_section, strict=True)
    ])


# ---------------------------------------------------------------------------- Layout
def test_layout_counts_and_indices() -> None:
    layout = Layout.uniform(3, 4)
    assert layout.nodes == 12
    assert layout.intervals == 9
    np.testing.assert_array_equal(layout.interval_start, [0, 1, 2, 4, 5, 6, 8, 9, 10])
    np.testing.assert_array_equal(layout.interval_section, [0, 0, 0, 1, 1, 1, 2, 2, 2])
    np.testing.assert_array_equal(layout.node_section, [0] * 4 + [1] * 4 + [2] * 4)


@pytest.mark.parametrize(("sections", "nodes"), [(1, 3), (2, 5), (3, 12), (5, 7)])
def test_layout_intervals_never_cross_a_join(sections: int, nodes: int) -> None:
    layout = Layout.uniform(sections, nodes)
    k0 = layout.interval_start
    assert len(k0) == layout.intervals == sections * (nodes - 1)
    assert len(layout.interval_section) == layout.intervals
    assert len(layout.node_section) == layout.nodes
    # start and end node of every interval lie in the interval's own section
    np.testing.assert_array_equal(layout.node_section[k0], layout.interval_section)
    np.testing.assert_array_equal(layout.node_section[k0 + 1], layout.interval_section)
    # each node is the start of exactly one interval except the last of each section
    last = {s * nodes + nodes - 1 for s in range(sections)}
    assert set(k0.tolist()) == set(range(layout.nodes)) - last


def test_layout_sections_of_different_sizes() -> None:
    layout = Layout((3, 5, 2))
    assert (layout.sections, layout.nodes, layout.intervals) == (3, 10, 7)
    np.testing.assert_array_equal(layout.section_start, [0, 3, 8])
    np.testing.assert_array_equal(layout.section_end, [2, 7, 9])
    np.testing.assert_array_equal(layout.interval_start, [0, 1, 3, 4, 5, 6, 8])
    np.testing.assert_array_equal(layout.interval_section, [0, 0, 1, 1, 1, 1, 2])
    np.testing.assert_array_equal(layout.intervals_in_section, [2, 2, 4, 4, 4, 4, 1])
    assert [len(part) for part in layout.split(np.arange(10))] == [3, 5, 2]
    with pytest.raises(ValueError, match="at least 2 nodes"):
        Layout((4, 1))


# ---------------------------------------------------------------------------- model
@pytest.mark.parametrize("seed", range(3))
def test_model_jacobians_match_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 7
    x = np.column_stack([rng.uniform(-3, 3, (n, 2)), rng.uniform(-4, 4, n)])
    u = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-1, 1, n)])
    sigma = rng.uniform(0.5, 5.0, n)
    A, B, S = jacobians(x, u, sigma)
    assert A.shape == (n, 3, 3) and B.shape == (n, 3, 2) and S.shape == (n, 3)

    def big_f(x, u, sigma):  # F = sigma * f, the time-dilated dynamics
        return sigma[:, None] * dynamics(x, u)

    h = 1e-6
    for j in range(3):
        dx = np.zeros(3)
        dx[j] = h
        fd = (big_f(x + dx, u, sigma) - big_f(x - dx, u, sigma)) / (2 * h)
        np.testing.assert_allclose(A[:, :, j], fd, atol=1e-7)
    for j in range(2):
        du = np.zeros(2)
        du[j] = h
        fd = (big_f(x, u + du, sigma) - big_f(x, u - du, sigma)) / (2 * h)
        np.testing.assert_allclose(B[:, :, j], fd, atol=1e-7)
    fd = (big_f(x, u, sigma + h) - big_f(x, u, sigma - h)) / (2 * h)
    np.testing.assert_allclose(S, fd, atol=1e-7)


def test_model_heading_rate_is_speed_times_curvature() -> None:
    # a car cannot turn on the spot: zero speed gives zero heading rate at any curvature
    x = np.array([[0.0, 0.0, 0.3], [1.0, 2.0, -1.0]])
    u = np.array([[0.0, 1.0], [-2.0, 0.5]])
    f = dynamics(x, u)
    np.testing.assert_allclose(f[0], 0.0)
    np.testing.assert_allclose(f[1], [-2 * np.cos(-1.0), -2 * np.sin(-1.0), -1.0])


# ---------------------------------------------------------------------------- FOH
#: RK4 error bound for the default 4 substeps on intervals of up to ~0.6 m / 0.6 rad
#: (measured 4e-6 to 1.4e-5), and for 16 substeps (256 times smaller).
DEFAULT_ATOL, FINE_ATOL = 5e-5, 3e-7


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize(("substeps", "atol"), [(4, DEFAULT_ATOL), (16, FINE_ATOL)])
@pytest.mark.parametrize("nodes", [(12, 12, 12), (5, 12, 3)])
def test_foh_propagation_matches_fine_integration(seed: int, substeps: int, atol: float,
                                                  nodes: tuple[int, ...]) -> None:
    layout, X, U, sigma = random_reference(np.random.default_rng(seed), layout=Layout(nodes))
    disc = discretise(layout, X, U, sigma, substeps=substeps)
    fine = fine_propagation(layout, X, U, sigma)
    assert disc.propagated.shape == (layout.intervals, 3)
    np.testing.assert_allclose(disc.propagated, fine, rtol=0, atol=atol)
    np.testing.assert_allclose(disc.defects, fine - X[layout.interval_start + 1],
                               rtol=0, atol=atol)


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("model", [KinematicCar(), RateLimitedCar(2.7)], ids=["kinematic",
                                                                            "rate_limited"])
def test_propagate_is_the_state_part_of_the_discretisation(seed: int, model) -> None:
    """The merit's propagation alone gives the discretisation's end states bit for bit,
    for every model (its dynamics and its Jacobians' dF/dsigma are the same numbers)."""
    rng = np.random.default_rng(seed)
    layout, X, U, sigma = random_reference(rng, layout=Layout((12, 5, 9)))
    if model.n_x == 5:  # speed and steering states, acceleration and steering-rate controls
        X = np.column_stack([X, rng.uniform(-1, 1, (layout.nodes, 2))])
        U = rng.uniform(-1, 1, (layout.nodes, 2))
    np.testing.assert_array_equal(propagate(model, layout, X, U, sigma),
                                  discretise_model(model, layout, X, U, sigma).propagated)


def test_foh_is_first_order_hold_not_zero_order_hold() -> None:
    # a control ramp inside one interval: a zero-order hold on u_k would end elsewhere
    layout = Layout.uniform(1, 2)
    X = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    U = np.array([[0.0, 0.0], [1.0, 1.0]])  # speed and curvature ramp from 0 to 1
    disc = discretise(layout, X, U, np.array([2.0]), substeps=16)
    fine = fine_end(X[0], U[0], U[1], 2.0, 1.0)
    assert np.linalg.norm(fine) > 0.5  # the car moved and turned
    np.testing.assert_allclose(disc.propagated[0], fine, rtol=0, atol=1e-5)


def test_foh_more_substeps_converge_at_fourth_order() -> None:
    layout, X, U, sigma = random_reference(np.random.default_rng(7), nodes=5)
    sigma = sigma * 2  # long intervals so the RK4 error is well above the reference's
    fine = fine_propagation(layout, X, U, sigma)
    err4 = np.abs(discretise(layout, X, U, sigma, substeps=4).propagated - fine).max()
    err8 = np.abs(discretise(layout, X, U, sigma, substeps=8).propagated - fine).max()
    assert err4 > 1e-9
    assert err8 < err4 / 8  # RK4: halving the step divides the error by about 16


def test_foh_dynamically_feasible_path_has_zero_defects() -> None:
    """Nodes built by integrating the FOH controls themselves give zero defects."""
    rng = np.random.default_rng(3)
    layout, _, U, sigma = random_reference(rng)
    K_ = layout.section_nodes[0]
    X = np.empty((layout.nodes, 3))
    dtau = 1.0 / (K_ - 1)
    for s in range(layout.sections):
        X[s * K_] = [rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-3, 3)]
        for k in range(s * K_, s * K_ + K_ - 1):
            X[k + 1] = fine_end(X[k], U[k], U[k + 1], sigma[s], dtau)
    disc = discretise(layout, X, U, sigma)
    assert np.abs(disc.defects).max() < DEFAULT_ATOL
    # ... and a node moved off the path shows up as a defect of that size
    X[5, 1] += 0.1
    disc = discretise(layout, X, U, sigma)
    assert disc.defects[4, 1] == pytest.approx(-0.1, abs=DEFAULT_ATOL)
    # interval 5 starts from the moved node and carries the shift along: y_end moves by
    # A[1, 1] * 0.1 = 0.1, the heading not at all; every other interval is untouched
    assert disc.defects[5, 1] == pytest.approx(0.1, abs=DEFAULT_ATOL)
    assert np.abs(np.delete(disc.defects, [4, 5], axis=0)).max() < DEFAULT_ATOL


@pytest.mark.parametrize("seed", range(2))
@pytest.mark.parametrize(("substeps", "atol"), [(4, 2 * DEFAULT_ATOL), (16, 1e-6)])
def test_foh_matrices_match_finite_differences_of_fine_integration(
    seed: int, substeps: int, atol: float
) -> None:
    rng = np.random.default_rng(10 + seed)
    layout, X, U, sigma = random_reference(rng, sections=2, nodes=8)
    disc = discretise(layout, X, U, sigma, substeps=substeps)
    dtau = 1.0 / (layout.section_nodes[0] - 1)
    h = 1e-5
    for m, (k, s) in enumerate(zip(layout.interval_start, layout.interval_section,
                                   strict=True)):
        x0, u0, u1, sg = X[k], U[k], U[k + 1], sigma[s]

        def end(x0=x0, u0=u0, u1=u1, sg=sg):
            return fine_end(x0, u0, u1, sg, dtau, rtol=1e-13)

        A = np.column_stack([(end(x0=x0 + h * e) - end(x0=x0 - h * e)) / (2 * h)
                             for e in np.eye(3)])
        Bm = np.column_stack([(end(u0=u0 + h * e) - end(u0=u0 - h * e)) / (2 * h)
                              for e in np.eye(2)])
        Bp = np.column_stack([(end(u1=u1 + h * e) - end(u1=u1 - h * e)) / (2 * h)
                              for e in np.eye(2)])
        S = (end(sg=sg + h) - end(sg=sg - h)) / (2 * h)
        for name, got, want in (("A", disc.A[m], A), ("Bm", disc.Bm[m], Bm),
                                ("Bp", disc.Bp[m], Bp), ("S", disc.S[m], S)):
            np.testing.assert_allclose(got, want, rtol=0, atol=atol,
                                       err_msg=f"{name} of interval {m}")


def test_foh_control_sensitivity_is_split_between_both_ends() -> None:
    # The heading rate depends on the controls only, so with constant controls the
    # heading's sensitivity to u_k and to u_{k+1} is exactly half of the total each;
    # the position feels u_k more than u_{k+1} (it acts earlier).
    layout = Layout.uniform(1, 5)
    X = np.zeros((5, 3))
    U = np.tile([1.0, 0.5], (5, 1))
    sigma = 2.0
    disc = discretise(layout, X, U, np.array([sigma]))
    dt = sigma / 4
    np.testing.assert_allclose(disc.Bm[:, 2], disc.Bp[:, 2], atol=1e-12)
    np.testing.assert_allclose(disc.Bm[:, 2] + disc.Bp[:, 2],
                               np.tile([dt * 0.5, dt * 1.0], (4, 1)), atol=1e-12)
    assert np.all(np.abs(disc.Bm[:, 1, 1]) > np.abs(disc.Bp[:, 1, 1]))
    # constant controls make the system autonomous: x_end = flow(sigma * dtau), so
    # dx_end/dsigma = dtau * f(x_end, u)
    np.testing.assert_allclose(disc.S, 0.25 * dynamics(disc.propagated, U[:4]), atol=1e-5)


@pytest.mark.parametrize("seed", range(3))
def test_z_makes_the_linear_model_exact_at_the_reference(seed: int) -> None:
    layout, X, U, sigma = random_reference(np.random.default_rng(20 + seed))
    disc = discretise(layout, X, U, sigma)
    k0 = layout.interval_start
    sig = sigma[layout.interval_section]

    def linear(X, U, sig):
        return (np.einsum("mij,mj->mi", disc.A, X[k0]) + np.einsum("mij,mj->mi", disc.Bm, U[k0])
                + np.einsum("mij,mj->mi", disc.Bp, U[k0 + 1]) + disc.S * sig[:, None] + disc.z)

    np.testing.assert_allclose(linear(X, U, sig), disc.propagated, atol=1e-10)
    # away from the reference the model is first-order accurate: the error of the
    # linear prediction shrinks quadratically with the size of the perturbation
    rng = np.random.default_rng(99)
    dX, dU = rng.normal(size=X.shape), rng.normal(size=U.shape)
    dsigma = rng.normal(size=sigma.shape)
    errors = []
    for eps in (1e-2, 5e-3):
        Xp, Up, sigma_p = X + eps * dX, U + eps * dU, sigma + eps * dsigma
        true = discretise(layout, Xp, Up, sigma_p).propagated
        errors.append(np.abs(linear(Xp, Up, sigma_p[layout.interval_section]) - true).max())
    assert errors[0] > 0
    assert 3.0 < errors[0] / errors[1] < 5.0


# ---------------------------------------------------------------------------- rollout
@pytest.mark.parametrize("step_m", [0.05, 0.1])
def test_rollout_matches_fine_integration_of_the_same_controls(step_m: float) -> None:
    """The dense re-simulation: FOH controls at the sample times, samples step_m apart."""
    rng = np.random.default_rng(30)
    layout, X, U, sigma = random_reference(rng)
    start = X[0]
    rows = rollout(layout, start, U, sigma, step_m)
    t, poses, v, kappa, section = rows[:, 0], rows[:, 1:4], rows[:, 4], rows[:, 5], rows[:, 6]
    np.testing.assert_allclose(poses[0], start)
    assert t[-1] == pytest.approx(sigma.sum())
    assert np.all(np.diff(t) > 0)
    # the controls at the sample times are the FOH blend of the node controls
    K_ = layout.section_nodes[0]
    begin = np.concatenate([[0.0], np.cumsum(sigma)])
    for sec in range(layout.sections):
        mine = section == sec
        node_t = begin[sec] + sigma[sec] * np.linspace(0.0, 1.0, K_)
        nodes = slice(sec * K_, sec * K_ + K_)
        np.testing.assert_allclose(v[mine], np.interp(t[mine], node_t, U[nodes, 0]), atol=1e-9)
        np.testing.assert_allclose(kappa[mine], np.interp(t[mine], node_t, U[nodes, 1]),
                                   atol=1e-9)
    np.testing.assert_allclose([v[0], kappa[0]], U[0])
    assert set(np.unique(section).tolist()) == set(range(layout.sections))
    # substeps are sized by the interval's mean speed, so none is longer than twice
    # step_m (and at most step_m itself, see below)
    chord = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    assert chord.max() <= 2 * step_m + 1e-9


def test_rollout_converges_to_the_fine_integration_of_the_same_controls() -> None:
    rng = np.random.default_rng(30)
    layout, X, U, sigma = random_reference(rng)
    x = X[0].copy()
    dtau = 1.0 / (layout.section_nodes[0] - 1)
    for k, s in zip(layout.interval_start, layout.interval_section, strict=True):
        x = fine_end(x, U[k], U[k + 1], sigma[s], dtau)
    errors = [np.abs(rollout(layout, X[0], U, sigma, step)[-1, 1:4] - x).max()
              for step in (0.1, 0.05, 0.025)]
    # exact heading, Simpson's rule for x and y: the error falls ~10x per halving
    # (measured 1.2e-5, 1.1e-6, 1.1e-7 m on these wild random controls)
    assert errors[0] / errors[1] > 4.0 and errors[1] / errors[2] > 4.0
    assert errors[2] < 1e-6


def test_rollout_samples_are_at_most_step_m_apart() -> None:
    layout = Layout.uniform(1, 3)
    U = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]])  # speed ramps 0 -> 1 -> 0
    rows = rollout(layout, np.zeros(3), U, np.array([2.0]), step_m=0.1)
    chord = np.hypot(*np.diff(rows[:, 1:3], axis=0).T)
    assert chord.sum() == pytest.approx(1.0, rel=1e-6)  # 1 m in all
    assert chord.max() <= 0.1 + 1e-9
