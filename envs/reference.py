"""A reference controller: LQR state feedback on the linearized system, as an array policy.

Not a learning method: it uses the model and the full state. It is here as a known-good policy
for tests and benchmarks (it balances task 2a indefinitely), and as a sanity floor for users.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg

from envs.physics import derivatives
from envs.rollout import NetworkPolicy, NetworkShape
from envs.tasks import Task

__all__ = ["linearize", "lqr_policy"]


def linearize(task: Task, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of ṡ ≈ A s + B F at the upright equilibrium, by central differences.

    Cart friction is left out: sgn(ẋ) has no derivative at ẋ = 0.
    """
    p = dataclasses.replace(task.params, cart_friction=0.0)
    d = task.state_dim
    z = np.zeros(d)
    a = np.column_stack(
        [
            (derivatives(eps * e, 0.0, p) - derivatives(-eps * e, 0.0, p)) / (2 * eps)
            for e in np.eye(d)
        ]
    )
    b = (derivatives(z, eps, p) - derivatives(z, -eps, p)) / (2 * eps)
    return a, b


def lqr_policy(task: Task, angle_weight: float = 100.0, force_cost: float = 0.01) -> NetworkPolicy:
    """A linear ``NetworkPolicy`` from the continuous-time LQR gain (needs the full state: 1a, 2a).

    F = −K s, expressed in the task's scaled observation and passed through the network's
    force_max·tanh(·) output, which is linear near the equilibrium.
    """
    if not task.observe_velocities:
        raise ValueError(f"LQR needs the full state; task {task.code} hides the velocities")
    a, b = linearize(task)
    q = np.ones(task.state_dim)
    q[2::2] = angle_weight
    sol = scipy.linalg.solve_continuous_are(a, b[:, None], np.diag(q), np.array([[force_cost]]))
    gain = (b[None, :] @ sol).ravel() / force_cost
    shape = NetworkShape.for_task(task, n_hidden=0)
    weights = np.concatenate([-gain * task.observation_scale / task.params.force_max, [0.0]])
    return NetworkPolicy(shape, weights, task.params.force_max)
