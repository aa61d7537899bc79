"""Minimal batch closed loop (no ROS): plant + controller in one Python loop.

The loop order is exactly that of the ROS lockstep path, for every sample ``k``::

    y_k = plant.sense()          # sensor readings at t_k [m], [xb, yb, xs, ys]
    u_k = controller.update(y_k) # commands [A], [i_xb, i_yb, i_xa, i_ya]
    plant.advance(u_k)           # integrate [t_k, t_k+1) with u_k held (after the plant's delay buffer)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .state import N_STATE, TIME


class _Plant(Protocol):
    """What :func:`simulate` needs of a plant (``PlantSim``)."""

    @property
    def state(self) -> np.ndarray: ...

    def sense(self) -> np.ndarray: ...

    def advance(self, u: np.ndarray) -> None: ...


class _Controller(Protocol):
    """What :func:`simulate` needs of a controller (``AmbController``)."""

    def update(self, y: np.ndarray) -> np.ndarray: ...


@dataclass
class Trajectory:
    """Sampled closed-loop record: row k belongs to sample k (before ``advance``)."""

    t: np.ndarray  # (n,) sample times t_k [s] (plant state TIME)
    y: np.ndarray  # (n, 4) sensor readings [m]
    u: np.ndarray  # (n, 4) commands [A]
    states: np.ndarray | None = None  # (n, N_STATE) plant state at t_k, if recorded


def simulate(plant: _Plant, controller: _Controller, n_steps: int, record_states: bool = False) -> Trajectory:
    """Run ``n_steps`` samples of the closed loop (``PlantSim`` + ``AmbController``) and record them."""
    if n_steps < 0:
        raise ValueError(f"n_steps must be >= 0, got {n_steps}")
    t = np.empty(n_steps)
    y = np.empty((n_steps, 4))
    u = np.empty((n_steps, 4))
    states = np.empty((n_steps, N_STATE)) if record_states else None
    for k in range(n_steps):
        t[k] = plant.state[TIME]
        if states is not None:
            states[k] = plant.state
        yk = plant.sense()
        y[k] = yk
        uk = controller.update(yk)
        u[k] = uk
        plant.advance(uk)
    return Trajectory(t=t, y=y, u=u, states=states)
