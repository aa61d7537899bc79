"""The checks of ``conformance``: from what one run of the graph left (its result, its bag) to a row, PASS or
FAIL with the reason in words a controller author can act on (docs/controller-contract.md has the rules).

Every check reads the evidence only (the plant's end-of-run summary and events, the recorded samples and
commands, the node processes' exit codes and logs); none starts anything.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from ntzcb_sil.analysis.zones import min_clearances
from ntzcb_sil.bag.read import BagContents
from ntzcb_sil.run.graph import RunResult, exit_text
from ntzcb_sim_node.ros.foreign import REFUSED

HOLD_LIMIT = 0.5  # peak displacement / Cmin at which ISO 14839-2 zone D ("damage may occur") starts
CHANNELS = ("xb", "yb", "xs", "ys")


@dataclass
class Row:
    """One line of the table: ``check`` PASS/FAIL, ``detail`` (a failure: the reason), from run ``run``."""

    check: str
    ok: bool
    detail: str
    run: str

    def as_dict(self) -> dict[str, Any]:
        return {"check": self.check, "result": "PASS" if self.ok else "FAIL", "detail": self.detail, "run": self.run}


@dataclass
class Evidence:
    """What one run of the battery left: its name (the scenario), parameters, result and bag (None: none)."""

    name: str
    flat: dict[str, Any]
    result: RunResult
    bag: BagContents | None

    @property
    def summary(self) -> dict[str, Any]:
        return self.result.summary

    def events(self, kind: str, source: str | None = "plant") -> list[dict[str, Any]]:
        if self.bag is None:
            return []
        return [e for e in self.bag.events if e["kind"] == kind and (source is None or e["source"] == source)]

    def log_tail(self, name: str = "controller", lines: int = 3) -> str:
        tail = [ln.strip() for ln in self.result.logs.get(name, "").strip().splitlines()[-lines:] if ln.strip()]
        return f" (its log ends: {' | '.join(tail)})" if tail else " (its log is empty)"

    def controller_died(self) -> str:
        """How the controller process ended before the run did ("" if it did not)."""
        for p in self.result.problems:
            if p.startswith("process 'controller'") and "before the end of the run" in p:
                code = self.result.exit_codes.get("controller")
                how = exit_text(code) if code is not None else p
                return f"the command {how.split(' (')[0]} before the end of the run{self.log_tail()}"
        return ""

    @property
    def start_timeout(self) -> float:
        return float(self.flat.get("sim.start_timeout", 30.0))

    @property
    def command_timeout(self) -> float:
        return float(self.flat.get("sim.command_timeout", 2.0))


def _n(count: int, noun: str) -> str:
    return f"{count:,} {noun}{'' if count == 1 else 's'}"


def scheduled_failures(ev: Evidence) -> list[dict[str, Any]]:
    """The plant's acknowledgements of the scheduled left AMB failure (not the watchdog's)."""
    return [e for e in ev.events("left_amb_failure") if "watchdog" not in e["detail"]]


def _int(pattern: str, text: str) -> int | None:
    m = re.search(pattern, text)
    return int(m[1]) if m else None


def joins(ev: Evidence) -> Row:
    """The handshake: ``controller_ready`` heard before the plant started; the run not refused."""
    r, s = ev.result, ev.summary
    refusal = next((p for p in r.problems if p.startswith("the run was refused")), "")
    if s.get("stopped") == REFUSED or refusal:
        why = "; ".join(s.get("foreign") or []) or refusal
        hint = (" Every message the controller publishes (/amb/command, /events) must carry header.frame_id = "
                f"sim.run_id (NTZCB_RUN_ID, here {ev.flat.get('sim.run_id')!r})") if "of another run" in why else (
                " A run has one publisher of /amb/command and of /sensors/displacement: publish commands from one "
                "node, and nothing on /sensors/displacement")
        return Row("joins", False, f"the plant refused to start: {why}.{hint}", ev.name)
    plant_log = r.logs.get("plant", "")
    if not s and r.exit_codes.get("controller") not in (None, 0) and not r.plant_samples:
        code = r.exit_codes["controller"]
        hint = ("; start it with an interpreter that has rclpy and msgs_config (e.g. .venv/bin/python SCRIPT)"
                if "ModuleNotFoundError" in r.logs.get("controller", "") else "")
        return Row("joins", False, f"the command {exit_text(code).split(' (')[0]} before the first sample"
                   f"{ev.log_tail()}{hint}", ev.name)
    m = re.search(r"starting after ([\d.]+) s without all peers .*not announced: ([^)]*)\)", plant_log)
    if m and "controller" in m[2]:
        qos = ""
        logs = plant_log + r.logs.get("controller", "")
        if "incompatible QoS" in logs:
            pol = re.search(r"incompatible QoS.*?Last incompatible policy: (\w+)", logs, re.S)
            qos = (f"; the plant saw a publisher with incompatible QoS ({pol[1] if pol else '?'}): /events must be "
                   "RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1000")
        died = ev.controller_died()
        return Row("joins", False, f"never announced controller_ready within sim.start_timeout {ev.start_timeout:g} s "
                   f"(the plant started without it){qos}{'; ' + died if died else ''}", ev.name)
    ready = ev.events("controller_ready", "controller")
    if not ready:
        return Row("joins", False, "no controller_ready event (source 'controller') in the bag", ev.name)
    return Row("joins", True, f"controller_ready heard (value {ready[0]['value']:g}), the plant started with it",
               ev.name)


def started(ev: Evidence) -> bool:
    """Whether the plant published a sample (else only ``joins`` can say anything)."""
    return bool(ev.result.plant_samples) or bool(ev.bag is not None and len(ev.bag.sensors.seq))


def lockstep(ev: Evidence) -> Row:
    """Every sample answered once, ``seq`` and stamp the sample's, no watchdog timeout."""
    s = ev.summary
    if not s:
        return Row("lockstep", False, f"the plant did not finish the run ({'; '.join(ev.result.problems) or '?'})",
                   ev.name)
    steps, cmds = int(s.get("steps", 0)), int(s.get("commands", 0))
    problems = s.get("problems") or {}
    stale = int(s.get("stale_commands", 0))
    if stale:
        first = ev.events("stale_command")
        detail = first[0]["detail"] if first else ""
        seq = int(first[0]["value"]) if first else None
        at = _int(r"run at sample (\d+)", detail)
        if "not started" in detail:
            what = f"sent a command (seq {seq}) before the first sample"
        elif "ended" in detail:
            what = f"sent a command (seq {seq}) after the last sample"
        elif at is not None and seq == at:
            what = f"answered sample {at} twice"
        elif at is not None:
            what = f"answered sample {at} with seq {seq}"
        else:
            what = "sent commands for no pending sample"
        dead = ""
        if s.get("timeouts"):
            t = ev.events("controller_timeout")
            k = _int(r"no command for sample (\d+)", t[0]["detail"]) if t else None
            dead = (f"; then no command for sample {k} within {ev.command_timeout:g} s (sim.command_timeout): "
                    "presumed dead")
        return Row("lockstep", False, f"{what}: {_n(stale, 'command')} ignored as stale{dead}; the contract requires "
                   "one command per sample with seq = the sample's seq", ev.name)
    if problems.get("foreign_message"):
        return Row("lockstep", False, f"{_n(problems['foreign_message'], 'message')} ignored as another run's: the "
                   f"commands' header.frame_id must be sim.run_id (NTZCB_RUN_ID, here {ev.flat.get('sim.run_id')!r})",
                   ev.name)
    if s.get("timeouts"):
        t = ev.events("controller_timeout")
        k = _int(r"no command for sample (\d+)", t[0]["detail"]) if t else None
        died = ev.controller_died()
        return Row("lockstep", False, f"no command for sample {k if k is not None else '?'} within "
                   f"{ev.command_timeout:g} s (sim.command_timeout): presumed dead, the left end went to the catcher "
                   f"bearing{'; ' + died if died else ''}", ev.name)
    if problems.get("bad_stamp"):
        b = ev.events("bad_stamp")
        m = re.search(r"command for sample (\d+) stamped (-?\d+) ns, not (\d+) ns", b[0]["detail"] if b else "")
        what = (f"answered sample {m[1]} with stamp {int(m[2]):,} ns, not the sample's {int(m[3]):,} ns" if m
                else "stamped commands with another time than their sample's")
        return Row("lockstep", False, f"{what}: {problems['bad_stamp']:,} commands; header.stamp must be the "
                   "sample's header.stamp", ev.name)
    if problems.get("bad_command") or problems.get("absurd_command"):
        n = int(problems.get("bad_command", 0)) + int(problems.get("absurd_command", 0))
        b = ev.events("bad_command") or ev.events("absurd_command")
        return Row("lockstep", False, f"{n:,} commands with non-finite or absurd currents (the plant held the last "
                   f"valid one){': ' + b[0]['detail'] if b else ''}", ev.name)
    if cmds != steps:
        return Row("lockstep", False, f"answered {cmds:,} of {steps:,} samples", ev.name)
    if ev.bag is not None:
        cseq = ev.bag.commands["seq"]
        if not np.array_equal(cseq, ev.bag.sensors.seq):
            return Row("lockstep", False, f"the recorded commands ({len(cseq):,}) do not answer the recorded samples "
                       f"({len(ev.bag.sensors.seq):,}) one to one", ev.name)
    return Row("lockstep", True, f"{cmds:,} of {steps:,} samples answered once, seq and stamp the sample's", ev.name)


def _peaks(y: np.ndarray, flat: dict[str, Any], channels: tuple[str, ...]) -> tuple[str, float, float, float]:
    """The channel of the largest peak |y| / Cmin: (channel, peak [m], Cmin [m], ratio)."""
    cmin = min_clearances(flat)
    best = ("", 0.0, 1.0, -1.0)
    for i, ch in enumerate(CHANNELS):
        if ch in channels and len(y):
            peak = float(np.max(np.abs(y[:, i])))
            ratio = peak / cmin[ch] if np.isfinite(peak) else float("inf")
            if ratio > best[3]:
                best = (ch, peak, cmin[ch], ratio)
    return best


def _ended_badly(ev: Evidence) -> str:
    for kind in ("touchdown", "divergence", "penetration"):
        e = ev.events(kind)
        if e:
            word = "touched down" if kind == "touchdown" else "diverged" if kind == "divergence" else "penetrated"
            detail = e[0]["detail"].split(" [")[0]
            return f"the rotor {word} at t = {e[0]['t_apply']:.4f} s ({detail}): the loop is unstable"
    return ""


def holds_rotor(ev: Evidence) -> Row:
    """Levitated: every sensor stays within ``HOLD_LIMIT`` of its end's minimum clearance to the end."""
    if ev.bag is None or not len(ev.bag.sensors.y):
        return Row("holds the rotor", False, "no sample was recorded", ev.name)
    bad = _ended_badly(ev)
    if bad:
        return Row("holds the rotor", False, bad, ev.name)
    ch, peak, cmin, ratio = _peaks(ev.bag.sensors.y, ev.flat, CHANNELS)
    text = (f"peak |{ch}| {peak * 1e6:.3g} um = {ratio:.3g} of the clearance Cmin {cmin * 1e6:.3g} um")
    if not ratio < HOLD_LIMIT:
        return Row("holds the rotor", False, f"{text} (ISO 14839-2 zone D from {HOLD_LIMIT}): the rotor is not held",
                   ev.name)
    return Row("holds the rotor", True, f"{text} over {ev.bag.sensors.t[-1]:.3g} s", ev.name)


def survives_failure(ev: Evidence) -> Row:
    """AMB failure: answered to the end, no watchdog, the right end held after the left AMB failed."""
    name = "survives an AMB failure"
    s = ev.summary
    applied = scheduled_failures(ev)
    if not s or ev.bag is None:
        return Row(name, False, f"the run did not finish ({'; '.join(ev.result.problems) or '?'})", ev.name)
    if not applied:
        bad = _ended_badly(ev)
        t_sched = float(ev.flat.get("failure.time", 0.0))
        return Row(name, False, f"{bad or 'the run ended'} before the left AMB failure at t = {t_sched:g} s", ev.name)
    t_fail = float(applied[0]["t_apply"])
    rate = float(ev.flat.get("controller.rate_hz", 20000.0))
    k_fail = round(t_fail * rate)
    if s.get("timeouts"):
        t = ev.events("controller_timeout")
        k = _int(r"no command for sample (\d+)", t[0]["detail"]) if t else None
        return Row(name, False, f"no command for sample {k} within {ev.command_timeout:g} s (sim.command_timeout) "
                   f"{'after' if k is not None and k >= k_fail else 'before'} the failure at t = {t_fail:.4f} s: "
                   f"presumed dead{'; ' + ev.controller_died() if ev.controller_died() else ''}", ev.name)
    steps, cmds = int(s.get("steps", 0)), int(s.get("commands", 0))
    if cmds < steps:
        return Row(name, False, f"answered {cmds:,} of {steps:,} samples (the failure at sample {k_fail:,})", ev.name)
    bad = _ended_badly(ev)
    if bad:
        return Row(name, False, f"after the left AMB failure at t = {t_fail:.4f} s {bad}", ev.name)
    after = ev.bag.sensors.seq >= k_fail
    ch, peak, _cmin, ratio = _peaks(ev.bag.sensors.y[after], ev.flat, ("xs", "ys"))
    text = (f"after the failure at t = {t_fail:.4f} s the right end's peak |{ch}| is {peak * 1e6:.3g} um = "
            f"{ratio:.3g} Cmin")
    if not ratio < HOLD_LIMIT:
        return Row(name, False, f"{text} (zone D from {HOLD_LIMIT}): the right end is not held", ev.name)
    left = ev.bag.commands["left_active"][ev.bag.commands["seq"] >= k_fail]
    note = ("left_active false from the failure on" if len(left) and not left.any() else
            "left_active still true after the failure (harmless: the plant ignores the left currents once the left "
            "AMB has failed; the contract asks for false)")
    return Row(name, True, f"answered all {steps:,} samples; {text}; {note}", ev.name)


def no_stale(ev: Evidence) -> Row:
    """No command the plant had to ignore (late, duplicate, out of order), before or after the failure."""
    name = "no stale commands"
    s = ev.summary
    stale = int(s.get("stale_commands", 0)) if s else 0
    if not s:
        return Row(name, False, "the run did not finish: the plant's count is unknown", ev.name)
    if stale:
        first = ev.events("stale_command")
        seq = int(first[0]["value"]) if first else None
        applied = scheduled_failures(ev)
        rate = float(ev.flat.get("controller.rate_hz", 20000.0))
        when = ""
        if applied and seq is not None:
            k_fail = round(float(applied[0]["t_apply"]) * rate)
            when = " after the failure" if seq >= k_fail else " before the failure"
        return Row(name, False, f"{_n(stale, 'command')} ignored as stale{when} (the first for seq {seq}: "
                   f"{first[0]['detail'].split(' [')[0] if first else '?'})", ev.name)
    return Row(name, True, f"0 of {int(s.get('commands', 0)):,} commands stale", ev.name)


def shutdown(ev: Evidence) -> Row:
    """At the end of the run: SIGTERM ends the controller with exit code 0 within the grace period."""
    name = "clean shutdown on SIGTERM"
    r = ev.result
    died = ev.controller_died()
    if died:
        return Row(name, False, f"{died}: it must run until it gets SIGTERM", ev.name)
    if any(p == "process 'controller' ignored SIGTERM and was killed" for p in r.problems):
        return Row(name, False, "ignored SIGTERM for 10 s and was killed (SIGKILL): end on SIGTERM with exit code 0",
                   ev.name)
    code = r.exit_codes.get("controller")
    took = r.term_seconds.get("controller")
    if code is None:
        return Row(name, False, "the controller process was never started", ev.name)
    if code != 0:
        return Row(name, False, f"the command {exit_text(code).split(' (')[0]} on SIGTERM: it must exit with code 0"
                   f"{ev.log_tail()}", ev.name)
    return Row(name, True, f"exit code 0{f', {took:.2f} s after SIGTERM' if took is not None else ''}", ev.name)
