"""The plant side of one control sample (no ROS).

:class:`PlantLoop` is what the plant node runs per sample: apply the failure events due, sense, filter the
sensors through the active faults, add the test excitation to its axis when the plant is its summing point
(``controller.excite_at = plant``: the published reading is ``y + e``); then, with a command, filter it
through the amplifier faults, integrate one period and check the numerical safety limits. The pure closed
loop that drives it with the controller is the system's (:func:`ntzcb_sil.run.batch_loop.run_batch`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ntzcb_sim_node.core.config import PlantConfig
from ntzcb_sim_node.core.excitation import Excitation, make_excitation
from ntzcb_sim_node.core.faults import FailureSpec, FaultEngine
from ntzcb_sim_node.core.plant import ABSURD_COMMAND, PENETRATION, DivergenceError, PlantSim
from ntzcb_sim_node.core.state import Support
from ntzcb_sim_node.core.statics import bias_currents

PLANT_EVENT_ID0 = 1_000_000
# Run-time problems that repeat (bad, absurd or stale commands) raise an event at their 1st occurrence and
# then at every REPORT_EVERY-th one, so a misbehaving peer cannot flood /events; all are counted.
REPORT_EVERY = 1000


class ProblemCounter:
    """Occurrences of each kind of run-time problem; :meth:`note` says which ones to report (rate limit)."""

    def __init__(self, every: int = REPORT_EVERY) -> None:
        self.every = every
        self.counts: dict[str, int] = {}

    def note(self, kind: str) -> int:
        """Count one occurrence of ``kind``; return its running count if it is to be reported, else 0."""
        n = self.counts.get(kind, 0) + 1
        self.counts[kind] = n
        return n if (n - 1) % self.every == 0 else 0


def initial_support(cfg: PlantConfig) -> Support:
    return Support.levitated() if cfg.sim.initial_support == "levitated" else Support.ntzcb()


def scheduled_failures(cfg: PlantConfig) -> list[FailureSpec]:
    """The configuration's failure schedule, ids from 1 in time order."""
    return [
        FailureSpec(e["kind"], e["target"], e["time"], e["duration"], e["value"], id=i, source="schedule")
        for i, e in enumerate(cfg.failures(), start=1)
    ]


@dataclass
class Sample:
    """One sensor sample as the plant publishes it."""

    k: int
    t: float
    y: np.ndarray
    valid: list[bool]
    events: list[FailureSpec]


@dataclass
class PlantLoop:
    """Plant + fault engine, stepped one control sample at a time."""

    cfg: PlantConfig
    schedule: bool = True
    plant: PlantSim = field(init=False)
    faults: FaultEngine = field(init=False)
    stopped: str = field(init=False, default="")  # reason the run must end ("" while healthy)
    excitation: Excitation | None = field(init=False, default=None)  # summed here (excite_at = plant), or None

    def __post_init__(self) -> None:
        cfg = self.cfg
        rate = cfg.rate_hz
        self.plant = PlantSim(cfg.plant, rate, initial_support(cfg), cfg.sim.delay_samples, cfg.sim.substeps or None,
                              event_substeps=cfg.sim.event_substeps)
        self.faults = FaultEngine(rate, seed=cfg.plant.sensor.seed)
        if self.schedule:
            for spec in scheduled_failures(cfg):
                self.faults.schedule(spec)
        self.n_steps = round(cfg.sim.duration * rate) if cfg.sim.duration > 0 else 0
        self.last_command = np.asarray(bias_currents(cfg.plant, initial_support(cfg)), dtype=float)
        self._next_event_id = PLANT_EVENT_ID0
        self.problems = ProblemCounter()
        self._contacts_until = -1  # last sample of the open event window (/plant/contacts)
        self._window = max(0, round(cfg.sim.event_window * rate))
        self.excitation = make_excitation(cfg.excitation, rate, at="plant")

    @property
    def k(self) -> int:
        return self.plant.k

    @property
    def t(self) -> float:
        return self.plant.k / self.cfg.rate_hz

    @property
    def contacts_due(self) -> bool:
        """Whether the catcher's contacts are recorded at this sample: from each failure event applied until
        ``sim.event_window`` after it, or always with ``sim.contacts_always``."""
        return self.cfg.sim.contacts_always or self.plant.k <= self._contacts_until

    @property
    def done(self) -> bool:
        return bool(self.stopped) or (self.n_steps > 0 and self.plant.k >= self.n_steps)

    def plant_event(self, kind: str, detail: str, target: str = "", value: float = 0.0) -> FailureSpec:
        self._next_event_id += 1
        return FailureSpec(kind, target, self.t, 0.0, value, id=self._next_event_id, source="plant", detail=detail)

    def report(self, kind: str, detail: str, target: str = "", value: float = 0.0) -> list[FailureSpec]:
        """A repeating problem: counted; an event (as a list) at its 1st and every ``REPORT_EVERY``-th time."""
        n = self.problems.note(kind)
        if not n:
            return []
        return [self.plant_event(kind, f"{detail} [occurrence {n}; reported every {self.problems.every}]",
                                 target, value)]

    def sample(self) -> Sample:
        """Apply the events due at this sample, then sense."""
        k = self.plant.k
        support, applied = self.faults.before_sample(k, self.plant.support)
        if applied:
            self._contacts_until = max(self._contacts_until, k + self._window)
        if support != self.plant.support:
            self.plant.set_support(support)
            if self.faults.left_failed and self.cfg.sim.spin_down_after_failure:
                self.plant.spin_down = True
        y, valid = self.faults.filter_sensors(self.plant.sense())
        exc = self.excitation
        if exc is not None:  # on a copy: the fault engine keeps the reading it saw (a stuck sensor holds it)
            y = y.copy()
            y[exc.channel] += exc.value(k)
        return Sample(k, self.t, y, valid, applied)

    def advance(self, command: np.ndarray | None) -> list[FailureSpec]:
        """Integrate [t_k, t_k+1) with ``command`` (None: hold the last one); return plant events raised.

        A command of the wrong shape or with a NaN/inf entry is never integrated: the last valid command is
        held and a ``bad_command`` event raised. An entry beyond 10 x ``amb.current_limit`` is an amplifier
        fault: applied saturated (as every current is) with an ``absurd_command`` event. Both are rate-limited
        (:data:`REPORT_EVERY`). A non-finite state (``divergence``), a contact penetration beyond
        ``ntzcb.max_penetration`` (``penetration``) or the rotor reaching the AMB air gap (``touchdown``)
        stops the run (``stopped``) with an event; the state stays finite.
        """
        events: list[FailureSpec] = []
        if command is None:
            u = self.last_command
        else:
            try:
                u = np.asarray(command, dtype=float)
                ok = u.shape == (4,) and all(map(math.isfinite, u.tolist()))
            except (TypeError, ValueError):
                ok = False
            if not ok:
                events += self.report("bad_command", f"rejected command {_describe(command)}: held the last valid")
                u = self.last_command
            else:
                self.last_command = u
        try:
            flags = self.plant.advance(self.faults.filter_command(u))
        except DivergenceError as e:
            self.stopped = "divergence"
            events.append(self.plant_event("divergence", str(e)))
            return events
        if flags:
            events += self._step_warnings(flags, u)
            if self.stopped:
                return events
        events.extend(self._safety_checks())
        return events

    def _step_warnings(self, flags: int, u: np.ndarray) -> list[FailureSpec]:
        events: list[FailureSpec] = []
        if flags & ABSURD_COMMAND:
            lim = self.cfg.plant.amb.current_limit
            events += self.report("absurd_command", f"command {u.tolist()!r} A beyond 10 x amb.current_limit "
                                  f"({lim:g} A): amplifier fault, applied saturated at +-{lim:g} A",
                                  value=float(np.max(np.abs(u))))
        if flags & PENETRATION:
            pen, lim = self.plant.max_penetration(), self.cfg.plant.ntzcb.max_penetration
            self.stopped = "penetration"
            events.append(self.plant_event("penetration", f"contact penetration {pen * 1e6:.2f} um > "
                                           f"ntzcb.max_penetration {lim * 1e6:.2f} um: outside the contact "
                                           "model; run stopped", value=pen))
        return events

    def _safety_checks(self) -> list[FailureSpec]:
        gap = self.cfg.plant.amb.air_gap
        ra, rb = self.plant.station_radii()
        if ra < gap and rb < gap:
            return []
        for name, r in (("a", ra), ("b", rb)):
            if r >= gap:
                self.stopped = "touchdown"
                return [self.plant_event("touchdown", f"rotor at AMB {name} moved {r * 1e6:.1f} um >= air gap "
                                         f"{gap * 1e6:.1f} um", target=name, value=r)]
        return []


def _describe(command: object) -> str:
    """A short repr of a rejected command."""
    text = repr(command.tolist() if isinstance(command, np.ndarray) else command)
    return text if len(text) <= 200 else f"{text[:200]}..."
