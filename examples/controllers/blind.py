"""An obstacle-blind controller of a user's: a PD tracker of the scenario's path, in Python.

It is what a team might bring to odin-cosim to verify: it follows the path
through the waypoints at the path's speed, holds the vehicle level at its
start heading, and knows nothing of the obstacles (so ``verify`` falsifies its
safety and a campaign shows it colliding where ours does not).

Use it from a scenario, a ``verify --config`` file or a campaign
configuration (the module is found next to that file)::

    [controller]
    python = "blind:factory"
    sample_time = 0.1

The interface (docs/user-controllers.md): ``factory(scenario)`` returns an
object with ``update(t, state) -> thrusts``: ``state`` the 12 states
``x y z phi theta psi u v w p q r`` (m, rad, m/s, rad/s), the result the 8
thruster forces ``thrust_1 .. thrust_8`` (N); ``reset()`` is optional.
"""

from __future__ import annotations

import numpy as np

from odin_cosim.control.reference import ReferencePath
from odin_cosim.model.allocation import allocation_matrix

__all__ = ["BlindTracker", "factory"]


def _rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body to inertial rotation (z-y-x Euler angles)."""
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return np.array([
        [cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
        [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
        [-st, ct * sf, ct * cf],
    ])


class BlindTracker:
    """PD tracking of the path's reference point, drag and net weight fed forward, attitude held level.

    Parameters
    ----------
    scenario : odin_cosim.scenario.definition.Scenario
        The run: its path (waypoints and speed), current, start heading and plant parameters.
    bandwidth : float
        Natural frequency of the position loop (rad/s), critically damped.
    """

    def __init__(self, scenario, bandwidth: float = 1.0) -> None:
        params = scenario.plant_parameters()
        self.path = ReferencePath(scenario.path.waypoints, scenario.path.speed)
        self.current = np.asarray(scenario.current, dtype=float)
        self.heading = float(scenario.start.attitude[2])
        self.mass = params.mass + np.array([params.added_mass_x, params.added_mass_y, params.added_mass_z])
        self.inertia = np.array([params.inertia_x, params.inertia_y, params.inertia_z])
        self.drag = np.array([params.damping_quadratic_x, params.damping_quadratic_y, params.damping_quadratic_z])
        self.net_weight = params.mass * params.gravity - params.buoyancy
        self.allocation = np.linalg.pinv(allocation_matrix(params))
        self.thrust_max = params.thrust_max
        self.wn = float(bandwidth)
        self.dt = 0.05  # s, for the reference velocity by central differences

    def reset(self) -> None:
        """Nothing to forget: the tracker keeps no state between updates."""

    def update(self, t: float, state: np.ndarray) -> np.ndarray:
        """The 8 thrusts (N) that pull the vehicle toward the path's point at time ``t``."""
        position, angles, velocity, rates = state[0:3], state[3:6], state[6:9], state[9:12]
        rotation = _rotation(*angles)
        target = self.path.pose_at(t)[0:3]
        target_velocity = (self.path.pose_at(t + self.dt)[0:3] - self.path.pose_at(max(t - self.dt, 0.0))[0:3]) / (
            t + self.dt - max(t - self.dt, 0.0))
        relative = target_velocity - self.current  # the body moves through the water, the water with the current
        ground_velocity = rotation @ velocity + self.current
        force = self.mass * (self.wn**2 * (target - position) + 2.0 * self.wn * (target_velocity - ground_velocity))
        force += self.drag * np.abs(relative) * relative  # the water's drag at the reference speed
        force[2] -= self.net_weight  # z down: a heavy vehicle needs lift
        attitude_error = angles - np.array([0.0, 0.0, self.heading])
        attitude_error[2] = (attitude_error[2] + np.pi) % (2.0 * np.pi) - np.pi
        moment = -self.inertia * (4.0 * attitude_error + 4.0 * rates)
        tau = np.concatenate([rotation.T @ force, moment])
        return np.clip(self.allocation @ tau, -self.thrust_max, self.thrust_max)


def factory(scenario) -> BlindTracker:
    """The controller odin-cosim calls once per run: ``python = "blind:factory"``."""
    return BlindTracker(scenario)
