"""The controller's per-sample logic around the PID law (pure, shared by the ROS node and the batch path).

Per sample ``k`` with readings ``y`` and validity flags: events due at ``k`` are applied first (a left-AMB
failure stops the left channels from its sample on; a controller stall makes the controller silent over its
window), then invalid channels are replaced by their last valid reading, then the test excitation of
``controller.excite_*`` (if any and ``controller.excite_at = controller``, :mod:`ntzcb_sim_node.core.excitation`)
is added to its axis (the summing point of ISO 14839-3: the law sees ``y + e``), then the PID runs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from amb_controller_node.core.config import ControllerConfig
from amb_controller_node.core.pid import AmbController, PidParams
from ntzcb_sim_node.core.excitation import Excitation, make_excitation
from ntzcb_sim_node.core.loop import initial_support
from ntzcb_sim_node.core.statics import bias_currents


def controller_loop(cfg: ControllerConfig) -> ControllerLoop:
    """The controller core of a configuration: its PID law, offsets, initial left flag and test excitation (the
    one summed in the controller: ``controller.excite_at = controller``)."""
    return ControllerLoop(cfg.pid, controller_offsets(cfg), left_active=initial_support(cfg).left_amb,
                          excitation=make_excitation(cfg.excitation, cfg.pid.rate_hz, at="controller"))


def controller_offsets(cfg: ControllerConfig) -> np.ndarray:
    """Gravity feed-forward currents of the controller (bias that holds the static state at t = 0) [A]."""
    if not cfg.controller.gravity_feedforward:
        return np.zeros(4)
    return np.asarray(bias_currents(cfg.plant, initial_support(cfg)), dtype=float)


class ControllerLoop:
    """Sample-indexed controller: ``on_sample(k, y, valid) -> command or None`` (None = stalled).

    ``excitation`` (None: off, no cost) adds its ``value(k)`` to its channel's reading before the law.
    """

    def __init__(self, params: PidParams, offsets: Sequence[float] | np.ndarray, left_active: bool = True,
                 excitation: Excitation | None = None) -> None:
        self.rate_hz = params.rate_hz
        self.pid = AmbController(params, offsets, left_active=left_active)
        self.excitation = excitation
        self._events: list[tuple[int, str, str, float]] = []  # (k_apply, kind, target, duration)
        self._last_valid = [0.0, 0.0, 0.0, 0.0]  # the held reading of each channel (dropouts)
        self._stall_until = -1  # -2 = for good
        self.stalled_samples = 0

    def k_apply(self, t_apply: float) -> int:
        return max(0, math.ceil(t_apply * self.rate_hz - 1e-9))

    def add_event(self, kind: str, target: str, t_apply: float, duration: float) -> None:
        """Register a failure event that concerns the controller (others are ignored)."""
        if kind in ("left_amb_failure", "controller_stall") or (kind == "amb_power_loss" and target != "right"):
            self._events.append((self.k_apply(t_apply), kind, target, duration))
            self._events.sort()

    def on_sample(self, k: int, y: Sequence[float] | np.ndarray,
                  valid: Sequence[bool] = (True, True, True, True)) -> np.ndarray | None:
        while self._events and self._events[0][0] <= k:
            _, kind, _target, duration = self._events.pop(0)
            if kind == "controller_stall":
                self._stall_until = -2 if duration <= 0.0 else k + max(1, round(duration * self.rate_hz))
            else:
                self.pid.left_active = False
        if self._stall_until == -2 or k < self._stall_until:
            self.stalled_samples += 1
            return None
        yy = y.tolist() if isinstance(y, np.ndarray) else [float(v) for v in y]  # plain floats: cheap per sample
        last = self._last_valid
        for i in range(4):
            if valid[i]:
                last[i] = yy[i]
            else:
                yy[i] = last[i]
        exc = self.excitation
        if exc is not None:
            yy[exc.channel] += exc.value(k)
        return self.pid.update(yy)

    def retune(self, params: PidParams) -> None:
        """Change the gains at run time, keeping every channel's state, offsets and the left flag."""
        old = self.pid
        new = AmbController(params, old.offsets, left_active=old.left_active)
        for a, b in zip(new.channels, old.channels, strict=True):
            a.set_state(b.state)
        self.pid = new

    @property
    def left_active(self) -> bool:
        return self.pid.left_active
