"""Torque-limited optimal recovery on the reduced linear model: a receding-horizon controller (MPC)
and the clairvoyant bound of a whole trial on that model.

The velocity-tracking STD of the benchmark's default reset is dominated by the recovery from the
random initial velocity, where the wheels' usable torque (about 2.2 N m before a wheel loses the
ball, docs/results.md) is what limits every controller. This module answers "how fast can any
controller recover under that limit?" on the reduced model of ``rl.control.linearize``:

- ``RecoveryQP``: min sum_k (z_k' Q z_k + u_k' R u_k) + z_N' P z_N over N control periods,
  z_{k+1} = A z_k + B u_k, |u_k + ff| <= limit per wheel (``ff``: the friction feed-forward added
  to the command), condensed to a dense QP in the held torques of its move blocks and solved with
  DAQP through CasADi's ``conic``. P solves the discrete Riccati equation of (A, B, Q, R), so a short horizon
  approximates the infinite one.
- ``MPCController``: the LQR teacher's state estimate (``rl.control.lqr.LQRController``, memoryless,
  without its clamps) and friction feed-forward, with the first move of ``RecoveryQP`` instead of
  the clamped linear feedback.
- ``clairvoyant_bound``: the problem over the whole trial from the trial's true initial state, with
  the tilt bounded too, i.e. the smallest tracking cost the reduced model admits under the limits
  (sparse, with OSQP). The reduced model is linearized at rest, where the roller contacts drag the
  rolling ball more than at speed (docs/results.md), so this bounds the model, not the simulator.

The state used here drops the ball position and yaw of the reduced state (``TRACKING_STATE``):
they integrate the velocities and enter nothing else in the linear model (their columns of A are
unit vectors), and the cost does not weigh them. Units SI (m/s, rad, rad/s, N m).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from rl.control.linearize import REDUCED_STATE
from rl.control.lqr import LQRController, LQRError, solve_lqr
from rl.tasks import Observation

TRACKING_STATE = ("roll", "pitch", "vx", "vy", "wx", "wy", "wz")
TRACKING_INDEX = tuple(REDUCED_STATE.index(n) for n in TRACKING_STATE)

# The plan keeps each wheel within 1.8 N m, the output is clipped at the teacher's 2.2 N m: the margin is
# for the feedback of the next periods (planned to 2.2 N m, 1 of 20 validation trials fell, a wheel losing
# the ball while saturated; docs/results.md, "Recovery MPC").
DEFAULT_PLAN_LIMIT = 1.8  # N m
# move blocking of the controller's plan (periods per held torque): the first moves free, the tail coarse;
# 33 values instead of 180, 0.2 % above the free plan's cost on a saturated recovery, 23x faster (bench/bench_mpc_qp.py)
DEFAULT_BLOCKS = (1, 1, 2, 2, 4, 4, 8, 8, 10, 10, 10)
# the bound's cost: the benchmark's tracking errors alone (vx, vy [m/s], wz [rad/s]); the small weights
# on tilt, tilt rates and torque only make the optimum unique
BOUND_STATE_WEIGHTS = (1e-4, 1e-4, 1.0, 1.0, 1e-4, 1e-4, 1.0)
BOUND_TORQUE_WEIGHT = 1e-4


def tracking_model(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the reduced linearization restricted to TRACKING_STATE (7 x 7, 7 x 3)."""
    i = list(TRACKING_INDEX)
    rest = [k for k in range(A.shape[0]) if k not in i]
    if np.abs(A[np.ix_(i, rest)]).max() > 1e-3:  # finite-difference noise is ~2e-4
        raise LQRError(
            "the linearization's position or yaw enters the velocity dynamics; the recovery QP needs it not to"
        )
    return np.asarray(A, float)[np.ix_(i, i)], np.asarray(B, float)[i, :]


def riccati(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Solution P of the discrete algebraic Riccati equation (cost-to-go z' P z)."""
    from scipy.linalg import solve_discrete_are

    return solve_discrete_are(A, B, Q, R)


TRACKED_OUTPUTS = ("vx", "vy", "wz")  # the benchmark's tracked signals, as rows of TRACKING_STATE


def rhp_zeros(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Right-half-plane transmission zeros [rad/s, continuous time, ln(zeta) / dt] of the tracking model
    (A, B) (TRACKING_STATE, 7 x 7 and 7 x 3) from the wheel torques to TRACKED_OUTPUTS, and their unit
    output directions (rows, in TRACKED_OUTPUTS): the generalized eigenvalues of the Rosenbrock pencil
    outside the unit circle and the output part of their left eigenvectors."""
    from scipy.linalg import eig

    n, m = B.shape
    C = np.zeros((len(TRACKED_OUTPUTS), n))
    for r, name in enumerate(TRACKED_OUTPUTS):
        C[r, TRACKING_STATE.index(name)] = 1.0
    pencil = np.block([[A, B], [C, np.zeros((len(C), m))]])
    E = np.zeros_like(pencil)
    E[:n, :n] = np.eye(n)
    lam, left = eig(pencil, E, left=True, right=False)
    keep = np.isfinite(lam) & (np.abs(lam) > 1.0)
    zeros = np.log(lam[keep].astype(complex)).real / dt
    directions = left[n:, keep].T.conj()
    directions = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    return zeros, directions


def step_tracking_limit(delta: np.ndarray, zeros: np.ndarray, directions: np.ndarray) -> float:
    """Smallest integral of |e|^2 [(m/s)^2 s for velocities] with which any bounded (not exponentially
    growing) input moves the outputs of a linear plant, from an equilibrium and over an infinite horizon,
    by the step ``delta`` (in TRACKED_OUTPUTS) through real right-half-plane zeros ``zeros`` [rad/s] with
    orthogonal output directions: sum_i 2 |eta_i . delta|^2 / z_i, the cheap-control limit of step
    tracking (Qiu and Davison 1993; Chen, Qiu and Toker 2000). No torque or tilt limit enters: it holds
    for unlimited torque and a clairvoyant controller."""
    delta = np.asarray(delta, float)
    return float(sum(2.0 * abs(np.vdot(eta, delta)) ** 2 / z for z, eta in zip(zeros, directions)))


@dataclass
class RecoveryQP:
    """Condensed finite-horizon LQ problem with per-wheel torque bounds (see the module docstring)."""

    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    horizon: int
    limit: float  # N m per wheel
    terminal: np.ndarray | None = None  # P; None: the Riccati solution of (A, B, Q, R)
    # move blocking: the plan holds each torque for these numbers of periods (their sum is the horizon);
    # None: a free torque every period
    blocks: tuple[int, ...] | None = None
    _solver: object = field(default=None, repr=False)
    _H: np.ndarray | None = field(default=None, repr=False)
    _F: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.horizon < 1:
            raise LQRError(f"the horizon must be at least 1 control period (got {self.horizon})")
        if not self.limit > 0:
            raise LQRError(f"the torque limit must be positive (got {self.limit})")
        n, m, N = self.A.shape[0], self.B.shape[1], self.horizon
        P = riccati(self.A, self.B, self.Q, self.R) if self.terminal is None else np.asarray(self.terminal, float)
        # z_k = Phi_k z_0 + sum_j Gam_kj u_j, k = 1..N
        Phi = np.zeros((N * n, n))
        Gam = np.zeros((N * n, N * m))
        powers = [np.eye(n)]
        for _ in range(N):
            powers.append(self.A @ powers[-1])
        for k in range(1, N + 1):
            Phi[(k - 1) * n : k * n] = powers[k]
            for j in range(k):
                Gam[(k - 1) * n : k * n, j * m : (j + 1) * m] = powers[k - 1 - j] @ self.B
        Qbar = np.kron(np.eye(N), self.Q)
        Qbar[-n:, -n:] = P
        Rbar = np.kron(np.eye(N), self.R)
        T = self._blocking()
        H = 2.0 * T.T @ (Gam.T @ Qbar @ Gam + Rbar) @ T
        self._H = 0.5 * (H + H.T)
        self._F = 2.0 * T.T @ Gam.T @ Qbar @ Phi  # gradient = F z0
        self._T = T
        self._Phi, self._Gam, self._Qbar = Phi, Gam, Qbar

    def _blocking(self) -> np.ndarray:
        """(3N x 3b) map from the b held torques to the N per-period ones."""
        m, N = self.B.shape[1], self.horizon
        blocks = self.blocks or (1,) * N
        if sum(blocks) != N or min(blocks) < 1:
            raise LQRError(f"move blocks {blocks} must be positive and sum to the horizon {N}")
        T = np.zeros((N * m, len(blocks) * m))
        k = 0
        for b, n in enumerate(blocks):
            for _ in range(n):
                T[k * m : (k + 1) * m, b * m : (b + 1) * m] = np.eye(m)
                k += 1
        return T

    def _qp(self):
        if self._solver is None:
            import casadi as ca

            nv = self._H.shape[0]
            sp = {"h": ca.Sparsity.dense(nv, nv), "a": ca.Sparsity(0, nv)}
            self._solver = ca.conic("recovery", "daqp", sp, {"error_on_fail": False})
        return self._solver

    def solve(self, z0: np.ndarray, ff: np.ndarray | None = None) -> np.ndarray:
        """Optimal torques (horizon x 3) [N m, net of ``ff``] from the state z0 (TRACKING_STATE)."""
        m = self.B.shape[1]
        nb = self._H.shape[0] // m
        ff = np.zeros(m) if ff is None else np.asarray(ff, float)
        lo, hi = np.tile(-self.limit - ff, nb), np.tile(self.limit - ff, nb)
        sol = self._qp()(h=self._H, g=self._F @ np.asarray(z0, float), lbx=lo, ubx=hi)
        if not self._qp().stats()["success"]:
            raise LQRError(f"the recovery QP has no solution ({self._qp().stats()['return_status']})")
        v = np.clip(np.asarray(sol["x"], float).ravel(), lo, hi)
        if not np.isfinite(v).all():
            raise LQRError("the recovery QP returned a non-finite solution")
        return (self._T @ v).reshape(self.horizon, m)

    def cost(self, z0: np.ndarray, u: np.ndarray) -> float:
        """The objective of the plan u (horizon x 3) from z0."""
        z = self._Phi @ z0 + self._Gam @ u.ravel()
        return float(
            z @ self._Qbar @ z + u.ravel() @ np.kron(np.eye(self.horizon), self.R) @ u.ravel() + z0 @ self.Q @ z0
        )

    def predict(self, z0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """States z_1 .. z_N (horizon x n) of the plan u from z0."""
        return (self._Phi @ z0 + self._Gam @ u.ravel()).reshape(self.horizon, -1)


@dataclass
class MPCController(LQRController):
    """The teacher's state estimate and feed-forward, with the first move of a RecoveryQP (``qp``)."""

    qp: RecoveryQP | None = None
    name: str = "mpc"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.qp is None:
            raise LQRError("MPCController needs its RecoveryQP")
        if self.K_history is not None or self.predictor is not None:
            raise LQRError("the recovery MPC does not model a wheel input delay; use the LQR on this model")

    def reset(self, spec, calib) -> None:
        super().reset(spec, calib)
        if spec.task != "velocity":
            raise LQRError("the recovery MPC is a velocity-tracking controller (--task velocity)")

    def act(self, obs: Observation) -> np.ndarray:
        z = self.state(obs, limit=False)[list(TRACKING_INDEX)]
        ff = self.wheel_friction(obs) if self.friction_ff is not None else np.zeros(3)
        u = self.qp.solve(z, ff)[0] + ff
        return np.clip(u, -self.torque_limit, self.torque_limit)


def clairvoyant_bound(
    A: np.ndarray,
    B: np.ndarray,
    z0: np.ndarray,
    steps: int,
    limit: float,
    tilt_limit: float,
    weights: Sequence[float] = BOUND_STATE_WEIGHTS,
    torque_weight: float = BOUND_TORQUE_WEIGHT,
    planned_steps: int = 300,
) -> tuple[np.ndarray, np.ndarray]:
    """The smallest tracking cost of the reduced model from its true initial state z0 (TRACKING_STATE):
    (states steps x n for steps 1..steps, torques steps x 3) of the optimal recovery with every wheel
    torque within ``limit`` [N m] and the tilt within ``tilt_limit`` [rad] over ``planned_steps``, then
    the unconstrained LQR of the same cost, whose cost-to-go is the plan's terminal cost.

    Solved in the sparse form (states and torques as variables, the dynamics as equality constraints)
    with OSQP: condensing the open-loop unstable model over 3 s is too ill-conditioned for the active-set
    solver (DAQP called feasible recoveries infeasible). Raises LQRError when OSQP finds no solution.
    """
    import casadi as ca

    n, m = B.shape
    Q, R = np.diag(weights), torque_weight * np.eye(m)
    P = riccati(A, B, Q, R)
    opti = ca.Opti("conic")
    Z, U = opti.variable(n, planned_steps + 1), opti.variable(m, planned_steps)
    opti.subject_to(Z[:, 0] == np.asarray(z0, float))
    opti.subject_to(Z[:, 1:] == ca.DM(A) @ Z[:, :-1] + ca.DM(B) @ U)
    opti.subject_to(opti.bounded(-limit, U, limit))
    opti.subject_to(opti.bounded(-tilt_limit, Z[0:2, 1:], tilt_limit))
    cost = sum(ca.bilin(ca.DM(Q), Z[:, k]) + ca.bilin(ca.DM(R), U[:, k]) for k in range(1, planned_steps))
    opti.minimize(cost + ca.bilin(ca.DM(R), U[:, 0]) + ca.bilin(ca.DM(P), Z[:, -1]))
    osqp = {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 100000, "polish": True}
    opti.solver("osqp", {"osqp": osqp, "error_on_fail": False})
    try:
        sol = opti.solve()
    except RuntimeError:
        raise LQRError(f"the recovery bound has no solution (OSQP: {opti.stats()['return_status']})") from None
    z, u = np.asarray(sol.value(Z)).T[1:], np.asarray(sol.value(U)).T
    if steps > planned_steps:
        K = solve_lqr(A, B, Q, R)
        zs, us, x = [], [], z[-1]
        for _ in range(steps - planned_steps):
            ui = -K @ x
            x = A @ x + B @ ui
            zs.append(x)
            us.append(ui)
        z, u = np.vstack([z, zs]), np.vstack([u, us])
    return z[:steps], u[:steps]
