"""Property-based tests of the gain and compliance maths: critical damping of full gain
matrices (repeated, nearly repeated and defective eigenvalues, the compensated two-arm gains),
and the compliances at near-singular Jacobians.

These are the matrices whose old treatment depended on the CPU: ``np.linalg.eig`` picks an
arbitrary basis of a repeated eigenvalue's eigenspace, whose conditioning differs from one
LAPACK kernel to another. Every property here is one of the mathematical object (the principal
square root, a compliance), so it holds whatever basis a kernel picks. Hypothesis draws the
shape of each case (eigenvalue pattern, gaps, seeds); numpy builds the matrix from a seed.
The examples are derandomised (see ``tests/conftest.py``): a run is reproducible.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from controllers import CartesianComputedTorque, JacobianTranspose, JointComputedTorque
from controllers.base import critical_damping_full
from controllers.jacobian_transpose import critical_damping_matrix
from harness.prediction.compliance_polytopes import stiffness
from harness.prediction.multi_arm import closed_loop_poles, compensation_adjoint, compensation_paper
from harness.prediction.polytopes import SingularComplianceError

seeds = st.integers(min_value=0, max_value=2**32 - 1)
# Eigenvalues of gain matrices [1/s²]: from a soft wrist (10) to a stiff task (10⁴).
eigenvalues = st.floats(min_value=10.0, max_value=1e4)
# Relative gaps between "repeated" eigenvalues: exact, at round-off, nearly repeated, apart.
gaps = st.sampled_from([0.0, 1e-15, 1e-13, 1e-10, 1e-7, 1e-4, 1e-2])


def _orthogonal(rng: np.random.Generator, n: int) -> np.ndarray:
    Q, R = np.linalg.qr(rng.normal(size=(n, n)))
    return Q * np.sign(np.diag(R))


def _spd(rng: np.random.Generator, n: int, low: float = 0.5, high: float = 5.0) -> np.ndarray:
    """A symmetric positive-definite matrix with eigenvalues in [low, high]."""
    Q = _orthogonal(rng, n)
    return (Q * rng.uniform(low, high, n)) @ Q.T


def _similarity(rng: np.random.Generator, cond: float) -> np.ndarray:
    """An invertible, non-orthogonal 6 × 6 matrix of condition number ``cond``."""
    s = np.exp(rng.uniform(0.0, np.log(cond), 6))
    s[0], s[1] = 1.0, cond
    return (_orthogonal(rng, 6) * s) @ _orthogonal(rng, 6)


def _clustered(value: float, gap: float, counts: tuple[int, ...]) -> np.ndarray:
    """Eigenvalues in clusters: cluster c has counts[c] values value·(c+1)·(1 + i·gap)."""
    return np.concatenate([value * (c + 1) * (1.0 + gap * np.arange(n)) for c, n in enumerate(counts)])


def _assert_principal_root(D: np.ndarray, K: np.ndarray, rtol: float = 1e-13) -> None:
    """D/2 is K's principal square root: (D/2)² = K, and D commutes with K, and its eigenvalues
    are positive (the square roots of K's)."""
    X = D / 2.0
    scale = np.abs(K).max()
    np.testing.assert_allclose(X @ X, K, rtol=0, atol=rtol * scale)
    np.testing.assert_allclose(D @ K, K @ D, rtol=0, atol=rtol * scale * np.abs(D).max())
    w = np.linalg.eigvals(X)
    assert (w.real > 0).all()


# The tolerances are the largest errors measured over 1000 random cases of each strategy
# (12/2026), times about 10: ‖(D/2)² − K‖ / ‖K‖ up to 4.4e-15 for a symmetric K,
# 8.7e-15 for one similar to it (cond(S) ≤ 30), 1.8e-14 for a defective one, 6.2e-15 for a
# compensated two-arm gain, 2e-15 for the gain that crashed the two-arm scenario. A wrong root
# (another square root, or the old eigenvector route on a defective K) errs by order 1.


@given(seed=seeds, value=eigenvalues, gap=gaps, counts=st.sampled_from([(6,), (3, 3), (2, 2, 2), (1, 5)]))
def test_critical_damping_of_symmetric_gains_with_repeated_eigenvalues(seed, value, gap, counts):
    """A symmetric positive-definite K with repeated or nearly repeated eigenvalues: D = 2 K^½
    is symmetric, (D/2)² = K, D commutes with K, and D's eigenvalues are 2 √λ."""
    rng = np.random.default_rng(seed)
    Q = _orthogonal(rng, 6)
    w = _clustered(value, gap, counts)
    K = (Q * w) @ Q.T
    K = 0.5 * (K + K.T)
    D = critical_damping_full(K)
    np.testing.assert_array_equal(D, D.T)
    _assert_principal_root(D, K)
    np.testing.assert_allclose(np.linalg.eigvalsh(D), np.sort(2.0 * np.sqrt(w)), rtol=1e-9)


@given(
    seed=seeds,
    value=eigenvalues,
    gap=gaps,
    counts=st.sampled_from([(6,), (3, 3), (2, 4), (1, 1, 4)]),
    cond=st.floats(min_value=1.0, max_value=30.0),
)
def test_critical_damping_of_gains_similar_to_symmetric_ones(seed, value, gap, counts, cond):
    """K = S Σ S⁻¹ with repeated eigenvalues and a non-orthogonal S (the compensated gains are
    of this kind): D = 2 K^½ is its principal root, and a perturbation of K at round-off
    (1e-15) moves D by round-off, not by the conditioning of an eigenvector basis."""
    rng = np.random.default_rng(seed)
    S = _similarity(rng, cond)
    w = _clustered(value, gap, counts)
    K = np.linalg.solve(S.T, (S * w).T).T  # S diag(w) S⁻¹
    D = critical_damping_full(K)
    _assert_principal_root(D, K)
    bumped = K.copy()
    bumped[rng.integers(6), rng.integers(6)] *= 1.0 + 1e-15
    moved = np.abs(critical_damping_full(bumped) - D).max() / np.abs(D).max()
    # Measured: at most 3.9e-15; the old eigenvector route moved D by 100 % or refused.
    assert moved < 5e-14


@given(value=eigenvalues, coupling=st.floats(min_value=-1.0, max_value=1.0), seed=seeds)
def test_critical_damping_of_a_defective_gain(value, coupling, seed):
    """A K with a Jordan block (positive eigenvalue, one eigenvector for two): not
    diagonalisable, yet its principal square root exists, and ë + 2 K^½ ė + K e = 0 is
    (d/dt + K^½)² e = 0, critically damped; the old code refused it."""
    rng = np.random.default_rng(seed)
    J = np.diag(np.full(6, value))
    J[0, 1] = coupling * value  # the block [[λ, c λ], [0, λ]]
    J[2:, 2:] = np.diag(value * rng.uniform(1.5, 3.0, 4))
    S = _similarity(rng, 10.0)
    K = S @ J @ np.linalg.inv(S)
    D = critical_damping_full(K)
    _assert_principal_root(D, K, rtol=2e-13)


@given(real=eigenvalues, imaginary=st.floats(min_value=1e-3, max_value=1.0), seed=seeds)
def test_gains_with_complex_eigenvalues_are_refused(real, imaginary, seed):
    """A K with eigenvalues λ ± i μ (μ ≥ 1e-3 λ) has no critical damping (its mode oscillates
    whatever D = 2 K^½): refused with a message that says so and shows the eigenvalues."""
    rng = np.random.default_rng(seed)
    block = np.diag(np.full(6, real))
    block[0, 1], block[1, 0] = imaginary * real, -imaginary * real
    S = _similarity(rng, 10.0)
    K = S @ block @ np.linalg.inv(S)
    with pytest.raises(ValueError, match="real positive eigenvalues"):
        critical_damping_full(K)


@given(value=st.floats(min_value=-1e4, max_value=0.0), symmetric=st.booleans(), seed=seeds)
def test_gains_with_a_non_positive_eigenvalue_are_refused(value, symmetric, seed):
    """A K with an eigenvalue ≤ 0 (a spring pushing away, or none) has no real square root:
    refused, for a symmetric K and a non-symmetric one alike."""
    rng = np.random.default_rng(seed)
    w = np.array([value, 100.0, 200.0, 300.0, 400.0, 500.0])
    S = _orthogonal(rng, 6) if symmetric else _similarity(rng, 10.0)
    K = S @ np.diag(w) @ np.linalg.inv(S)
    if symmetric:
        K = 0.5 * (K + K.T)
    with pytest.raises(ValueError, match="real positive eigenvalues"):
        critical_damping_full(K)


@given(kp=st.lists(eigenvalues, min_size=6, max_size=6))
def test_a_diagonal_gain_keeps_its_exact_critical_damping(kp):
    """A diagonal K gives 2 √kp bit for bit, as the six scalar gains do."""
    kp = np.array(kp)
    np.testing.assert_array_equal(critical_damping_full(np.diag(kp)), np.diag(2.0 * np.sqrt(kp)))


@given(
    seed=seeds,
    kp_2=st.sampled_from([250.0, 500.0, 750.0]),
    # Arm 1's change: softer (the shipped scenario's -250, arm 2 made stiffer), or stiffer by
    # up to 1500 1/s² (arm 2 softened, beyond what it has: no positive gain left).
    drop=st.floats(min_value=-400.0, max_value=1500.0),
    variant=st.sampled_from(["paper", "adjoint"]),
    lever=st.floats(min_value=0.0, max_value=0.5),
)
def test_compensated_two_arm_gains_are_damped_or_refused(seed, kp_2, drop, variant, lever):
    """Arm 2's K_Px as :func:`harness.campaign.two_arm_shard.compensate` builds it, kp₂ I plus
    eq. 23's ΔK₂ (either variant), is Λ₂⁻¹ times a symmetric matrix: real eigenvalues, the
    untouched rotation block's repeated. Where they are positive D = 2 K^½ is its principal
    root; where one is not (a drop larger than arm 2 can make up) it is refused, never an
    error of another kind."""
    rng = np.random.default_rng(seed)
    L1, L2 = _spd(rng, 6, 0.5, 8.0)[None], _spd(rng, 6, 0.5, 8.0)[None]
    K = kp_2 * np.eye(6)
    if variant == "paper":
        K[:3, :3] += compensation_paper((L1[:, :3, :3], L2[:, :3, :3]), drop * np.eye(3))[0]
    else:
        r1, r2 = rng.normal(size=(1, 3)), rng.normal(size=(1, 3))
        r1 *= lever / np.linalg.norm(r1)
        r2 *= lever / np.linalg.norm(r2)
        K += compensation_adjoint((L1, L2), (r1, r2), drop * np.eye(6))[0]
    w = np.linalg.eigvals(K)
    assert np.abs(w.imag).max() <= 1e-9 * np.abs(w).max()  # similar to a symmetric matrix
    if w.real.min() > 1e-6 * np.abs(w).max():
        _assert_principal_root(critical_damping_full(K), K)
    elif w.real.min() < -1e-6 * np.abs(w).max():
        with pytest.raises(ValueError, match="real positive eigenvalues"):
            critical_damping_full(K)


# Arm 2's K_Px of the paper-two-arms scenario's '250/500+adjoint@loaded' variant in the
# asymmetric-b configuration, as the run that crashed built it (12/2026, AMD EPYC, OpenBLAS
# 0.3.31): eigenvalues 504.0, 512.9, 750 (twice), 5330, 16130. np.linalg.eig returned an
# eigenvector matrix of condition number 5.5e16 for it (1e-14 on K[0, 0] gives 6.7), so the
# old check refused it on this CPU and not on others.
PAPER_TWO_ARMS_LOADED_K = np.array(
    [
        [
            923.6395216577508,
            -370.99606004934494,
            -2254.917618669053,
            34.09226224698424,
            -731.3174053045003,
            115.11652719939838,
        ],
        [
            -2.9156069848706064,
            779.6960075093636,
            21.23007911498599,
            -4.677882839449418,
            6.670156719232186,
            -84.20529296463364,
        ],
        [
            -69.38684617812428,
            72.94110637424117,
            1204.4497596655584,
            -0.4357781853620658,
            235.23861722025542,
            -22.65651648478598,
        ],
        [
            -14.767296001637316,
            196.49224037011013,
            74.86341049004768,
            718.2446567393208,
            22.767684993046054,
            -60.906074542549,
        ],
        [
            -891.0138962962437,
            1843.7550753998106,
            11613.394307212166,
            -164.44903386998066,
            4517.018842716513,
            -572.0588561062,
        ],
        [
            2621.6530855489744,
            -50278.43064183689,
            -2378.668364209014,
            8330.861548298012,
            -361.8757184815427,
            15833.792903087424,
        ],
    ]
)


def test_the_gain_that_crashed_the_two_arm_scenario_is_damped():
    """The matrix that made ``run-campaign scenarios/paper-two-arms.toml`` crash: D = 2 K^½ is
    its principal root, on any CPU, and a round-off change of K moves D by round-off."""
    K = PAPER_TWO_ARMS_LOADED_K
    D = critical_damping_full(K)
    _assert_principal_root(D, K)
    for bump in (1e-15, -1e-15, 1e-14):
        bumped = K.copy()
        bumped[0, 0] *= 1.0 + bump
        # Measured: at most 8.8e-16 relative.
        assert np.abs(critical_damping_full(bumped) - D).max() < 1e-14 * np.abs(D).max()


def test_the_two_arm_scenarios_compensated_gains_are_damped():
    """Every a-priori compensated K_Px that ``scenarios/paper-two-arms.toml`` builds (both
    variants, its three configurations; repeated eigenvalues 500 ×3 for the paper variant's
    untouched rotation block) has a critical damping, one batch for all as the controller
    computes it, and the closed chain it gives is stable."""
    from harness.campaign.two_arm_shard import compensate, episode_gains
    from harness.kinds.registry import load_campaign_scenario
    from harness.prediction.two_arm import ChainPredictor
    from harness.robot.two_arms import load_scene
    from harness.scenario.two_arms import TwoArmScenario

    scenario = load_campaign_scenario("scenarios/paper-two-arms.toml")
    assert isinstance(scenario, TwoArmScenario)
    variants = scenario.variants()
    n_configs = len(scenario.configurations)
    local = np.repeat(np.arange(n_configs), len(variants))
    variant = np.tile(np.arange(len(variants)), n_configs)
    q_star = np.stack([np.concatenate((c.q_1, c.q_2)) for c in scenario.configurations])[local]
    _, K = episode_gains(scenario, variant)
    assert K is not None
    rows = np.flatnonzero([variants[v].compensation != "" for v in variant])
    kinds = np.array([variants[v].compensation for v in variant[rows]])
    # The chain at q* of the compensated episodes, one row each, as compensate reads it.
    predictor = ChainPredictor(load_scene(scenario.scene))
    state = predictor.state(q_star[rows])
    compensate(scenario, K, rows, kinds, state)
    D = critical_damping_full(K[1])
    for k, d in zip(K[1][rows], D[rows], strict=True):
        _assert_principal_root(d, k)
    L = state.apparent_mass()
    poles = closed_loop_poles(
        (L[0], L[1]),
        ((K[0, rows], 2.0 * np.sqrt(K[0, rows])), (K[1, rows], D[rows])),  # arm 1's K is diagonal
        (state.r_hook_tcp[0], state.r_hook_tcp[1]),
        predictor.inertia_at_hook(state),
    )
    assert poles.real.max() < 0.0
    repeated = [np.isclose(np.linalg.eigvals(k).real, 500.0).sum() for k in K[1][rows[kinds == "paper"]]]
    assert min(repeated) == 3


def _jacobian(rng: np.random.Generator, sigma_min: float, nv: int = 7) -> np.ndarray:
    """A 6 × nv tool Jacobian whose smallest singular value is ``sigma_min`` times its largest
    (0: exactly singular, rank 5)."""
    U, V = _orthogonal(rng, 6), _orthogonal(rng, nv)[:6]
    s = np.geomspace(1.0, 0.05, 6)
    s[-1] = sigma_min
    return (U * s) @ V


near_singular = st.sampled_from([0.0, 1e-14, 1e-10, 1e-6, 1e-3, 1e-1])


@given(seed=seeds, sigma_min=near_singular)
def test_compliances_stay_finite_and_symmetric_near_a_singularity(seed, sigma_min):
    """At a near-singular or singular J, the compliances that need no inverse of J stay
    finite, symmetric (scalar gains) and positive semi-definite, and equal the paper's
    formulas written here: eq. 8, J K⁻¹ M⁻¹ Jᵀ; eq. 13, K⁻¹ (J M⁻¹ Jᵀ)_pp; eq. 18, K⁻¹."""
    rng = np.random.default_rng(seed)
    M = _spd(rng, 7, 0.05, 3.0)[None]
    J = _jacobian(rng, sigma_min)[None]
    Minv = np.linalg.inv(M[0])
    expected = {
        JointComputedTorque(7, kp=400.0): J[0, :3] @ Minv @ J[0, :3].T / 400.0,
        CartesianComputedTorque(7, kp=500.0): (J[0] @ Minv @ J[0].T)[:3, :3] / 500.0,
        JacobianTranspose(7, kp=2000.0): np.eye(3) / 2000.0,
    }
    # Measured over 600 cases: asymmetry at most 4.7e-16 of ‖H‖, distance to the formula 8.4e-16.
    for controller, H_expected in expected.items():
        H_batch = controller.compliance(M, J)
        assert H_batch is not None
        H = H_batch[0]
        assert np.isfinite(H).all()
        np.testing.assert_allclose(H, H.T, rtol=0, atol=5e-15 * np.abs(H).max())
        assert np.linalg.eigvalsh(0.5 * (H + H.T)).min() >= -1e-14 * np.abs(H).max()
        np.testing.assert_allclose(H, H_expected, rtol=0, atol=1e-14 * np.abs(H_expected).max())


@given(seed=seeds)
def test_a_singular_compliance_is_refused_as_a_stiffness(seed):
    """H at an exactly singular J (rank 2 position block) has no stiffness: ``stiffness``
    refuses it with a SingularComplianceError naming the row, not an inverse of round-off."""
    rng = np.random.default_rng(seed)
    J = _jacobian(rng, 0.1)
    J[2] = J[0] + J[1]  # the position rows span a plane
    M = _spd(rng, 7, 0.05, 3.0)
    H = CartesianComputedTorque(7, kp=500.0).compliance(M[None], J[None])
    with pytest.raises(SingularComplianceError) as refused:
        stiffness(np.concatenate([np.eye(3)[None] * 1e-3, H]))
    assert refused.value.indices.tolist() == [1]


@given(seed=seeds, sigma_min=near_singular)
def test_jacobian_transpose_damping_near_a_singularity(seed, sigma_min):
    """The Jacobian transpose's critical damping D = 2 Λ^½ (Λ^-½ K Λ^-½)^½ Λ^½ is finite and
    symmetric at any J; on the directions the tool can move in (all of them unless J is
    exactly singular) it satisfies its defining identity, (A^½ D A^½ / 2)² = A^½ K A^½ with
    A = Λ⁻¹ = J M⁻¹ Jᵀ, so every task mode of Λ ẍ + D ẋ + K x = 0 is critically damped."""
    rng = np.random.default_rng(seed)
    M = _spd(rng, 7, 0.05, 3.0)
    J = _jacobian(rng, sigma_min)
    A = J @ np.linalg.solve(M, J.T)
    kp = np.array([1e4, 1e4, 1e4, 200.0, 200.0, 200.0])
    D = critical_damping_matrix(A[None], kp)[0]
    assert np.isfinite(D).all()
    np.testing.assert_array_equal(D, D.T)
    a, U = np.linalg.eigh(0.5 * (A + A.T))
    a[a <= 1e-12 * a[-1]] = 0.0  # a singular J's directions the tool cannot move in
    A_half = (U * np.sqrt(a)) @ U.T
    Y = A_half @ D @ A_half / 2.0
    target = A_half @ np.diag(kp) @ A_half
    # The identity holds to the rounding of A^-½, which grows as 1/σ_min: measured at most
    # 1.3e-14 relative at σ_min = 0 (the null direction cut), 4.5e-13 at 1e-3, 1.6e-14 at 0.1,
    # but 1.5e-10 at 1e-6; checked where it is sharp.
    if sigma_min == 0.0 or sigma_min >= 1e-3:
        np.testing.assert_allclose(Y @ Y, target, rtol=0, atol=5e-12 * np.abs(target).max())


@given(seed=seeds, sampled=st.booleans(), damped=st.booleans())
def test_a_marginal_mode_is_never_counted_stable(seed, sampled, damped):
    """A joint with no stiffness (and no damping, or some) has a mode at rest that does not
    decay: a double eigenvalue at 0 (at 1 sampled), or a simple one. Round-off puts it ±1e-8
    off, with a sign that depends on the CPU; the stability check counts it not stable on every
    CPU, while the other, well-damped modes alone count as stable."""
    from harness.prediction.stability import linear_stability

    rng = np.random.default_rng(seed)
    M = _spd(rng, 7, 0.05, 3.0)[None]
    kp = np.diag(rng.uniform(50.0, 500.0, 7))
    K = -(M[0] @ kp)[None]  # M⁻¹ K = −kp: a computed-torque spring on every joint
    D = -(M[0] @ (2.0 * np.sqrt(kp)))[None]
    dt = 0.001 if sampled else None
    assert linear_stability(M, K, D, dt).stable.all()
    Q = _orthogonal(rng, 7)
    K_free = K.copy()
    K_free[0] = K[0] @ Q @ np.diag([0.0, 1, 1, 1, 1, 1, 1]) @ Q.T  # no stiffness along Q[:, 0]
    D_free = D.copy()
    if not damped:
        D_free[0] = D[0] @ Q @ np.diag([0.0, 1, 1, 1, 1, 1, 1]) @ Q.T
    result = linear_stability(M, K_free, D_free, dt)
    assert not result.stable.any()
    assert np.isinf(result.time_constant).all()


@given(seed=seeds, rank=st.sampled_from([0, 1, 2, 3]), m=st.sampled_from([3, 6]))
def test_a_deviation_polytopes_dimension_is_its_maps_rank(seed, rank, m):
    """H = U Vᵀ of rank r (a short or locked arm gives such compliances) has a polytope of full
    dimension exactly when r = 3: decided at the module's tolerance, not by comparing
    round-off singular values (near 1e-17) with numpy's default threshold (near 7e-16)."""
    from harness.numerics.box import Box
    from harness.prediction.polytopes import zonotopes

    rng = np.random.default_rng(seed)
    H = rng.normal(size=(3, rank)) @ rng.normal(size=(rank, m)) * 1e-4  # [m/N]
    polytope = zonotopes(H, Box.symmetric(np.full(m, 10.0)))
    assert bool(polytope.full_dim[0]) == (rank == 3)
    if rank < 3:
        assert polytope.volume[0] <= 1e-12 * (np.abs(H).max() * 10.0) ** 3
