"""Targeted mutation check (``make mutants``): does the test suite notice when the code under test is wrong?

Each mutant is one small, deliberate bug: a snippet of a source file replaced by a wrong version (a check
deleted, a comparison flipped, a fault made a no-op). The script copies the repository (the files git knows
plus the numba caches) to a temporary directory, and for each mutant applies it *to the copy*, runs the
mutant's tests there (``pytest -x``, with ``PYTHONPATH`` pointing at the copy, which it checks is what the
tests import), and restores the file. A mutant is *killed* if a test fails, and that test fails again with
the mutant and passes without it (on a loaded machine a ROS test can flake: such a test is deselected and
the mutant tried again, up to three times, else it is reported *flaky*); *survived* if all pass. The
working tree is never modified, so it is safe while other test runs use it.

    .venv/bin/python tools/mutants.py                 # every mutant (about an hour on a 2-core VM)
    .venv/bin/python tools/mutants.py --list          # ids, files and tests
    .venv/bin/python tools/mutants.py --only faults-stuck-held plant-free-filter
    .venv/bin/python tools/mutants.py --group faults --out mutants.json

A mutant that is known to survive carries ``survives``: the reason it is not a bug (an equivalent mutant)
or what would kill it. The exit code is 1 if a mutant without such a reason survived, or if a mutant no
longer applies (its snippet is gone: the list must follow the code). Figures and survivors:
docs/testing.md.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from xml.etree import ElementTree

ROOT = Path(__file__).resolve().parent.parent
PACKAGE_DIRS = ("", "ntzcb_sim_node", "amb_controller_node")  # PYTHONPATH entries (relative to the copy)

FAULTS = "ntzcb_sim_node/ntzcb_sim_node/core/faults.py"
LOOP = "ntzcb_sim_node/ntzcb_sim_node/core/loop.py"
PLANT_NODE = "ntzcb_sim_node/ntzcb_sim_node/plant_node.py"
PACING = "ntzcb_sim_node/ntzcb_sim_node/core/pacing.py"
STATS = "ntzcb_sil/bag/record_stats.py"
RECORDER = "ntzcb_sil/bag/recorder.py"
CONFIG = "ntzcb_sim_node/ntzcb_sim_node/core/config.py"
PARAMS = "ntzcb_sim_node/ntzcb_sim_node/core/params.py"
ENV = "ntzcb_sim_node/ntzcb_sim_node/ros/env.py"
POINT = "ntzcb_sil/studies/point.py"

# The tests each group of mutants is run against, fast ones first (-x stops at the first failure).
T_FAULTS = ("tests/test_faults.py", "tests/test_config.py", "tests/test_reliability_config.py",
            "tests/test_faults_ros.py")
T_PLANT_NODE = ("tests/test_free_running.py", "tests/test_reliability_ros.py", "tests/test_faults_ros.py",
                "tests/test_ros_modes.py")
T_STATS = ("tests/test_record_accounting.py", "tests/test_bags_roundtrip.py", "tests/test_mcap_batch.py",
           "tests/test_reliability_ros.py", "tests/test_bags_run.py")
T_CONFIG = ("tests/test_config_validation.py", "tests/test_config.py", "tests/test_plant_params.py",
            "tests/test_reliability_fuzz.py", "tests/test_reliability_config.py")
T_ENV = ("tests/test_network_env.py",)


@dataclass(frozen=True)
class Mutant:
    id: str
    path: str
    original: str  # must occur exactly once in the file
    replacement: str
    tests: tuple[str, ...]
    survives: str = ""  # why this mutant is expected to survive (empty: it must be killed)

    @property
    def group(self) -> str:
        return self.id.split("-")[0]


def M(id: str, path: str, original: str, replacement: str, tests: tuple[str, ...], survives: str = "") -> Mutant:
    return Mutant(id, path, original, replacement, tests, survives)


MUTANTS: list[Mutant] = [
    # ---------------------------------------------------------------- the fault engine (faults.py, loop.py)
    M("faults-filter-sensors-noop", FAULTS, "        if not self._active:\n            self._last_y = y\n",
      "        if True:\n            self._last_y = y\n", T_FAULTS),
    M("faults-filter-command-noop", FAULTS, "        if not self._active:\n            return u\n",
      "        if True:\n            return u\n", T_FAULTS),
    M("faults-controller-silent-noop", FAULTS,
      "        return self.controller_stalled_until == -2 or k < self.controller_stalled_until",
      "        return False", T_FAULTS),
    M("faults-stall-for-good-ignored", FAULTS, "self.controller_stalled_until = -2 if k_end < 0 else k_end",
      "self.controller_stalled_until = k_end", T_FAULTS),
    M("faults-onset-floor", FAULTS, "return max(0, math.ceil(t_apply * self.rate_hz - 1e-9))",
      "return max(0, math.floor(t_apply * self.rate_hz + 0.5))", T_FAULTS),
    M("faults-apply-one-late", FAULTS, "self.k_apply(self._pending[0].t_apply) <= k",
      "self.k_apply(self._pending[0].t_apply) < k", T_FAULTS),
    M("faults-duration-ignored", FAULTS, "k_end = -1 if spec.duration <= 0.0 else",
      "k_end = -1 if True else", T_FAULTS),
    M("faults-duration-one-long", FAULTS, "k + max(1, round(spec.duration * self.rate_hz))",
      "k + max(1, round(spec.duration * self.rate_hz)) + 1", T_FAULTS),
    M("faults-expiry-inclusive", FAULTS, "a.k_end < 0 or k < a.k_end", "a.k_end < 0 or k <= a.k_end", T_FAULTS),
    M("faults-both-keeps-left", FAULTS, 'target in ("left", "both")):', 'target in ("left",)):', T_FAULTS),
    M("faults-both-keeps-right", FAULTS, 'target in ("right", "both"):', 'target in ("right",):', T_FAULTS),
    M("faults-right-loss-ignored", FAULTS, "            support = replace(support, right_amb=False)\n",
      "            pass\n", T_FAULTS),
    M("faults-left-loss-no-magnet", FAULTS, "support = replace(support, left_amb=False, magnet=True)",
      "support = replace(support, left_amb=False)", T_FAULTS),
    M("faults-stuck-not-held", FAULTS, 'if kind in ("sensor_stuck", "sensor_dropout") else None',
      'if kind in ("sensor_dropout",) else None', T_FAULTS),
    M("faults-held-is-current", FAULTS, "                    out[c] = a.held[c]\n",
      "                    out[c] = y[c]\n", T_FAULTS),
    M("faults-dropout-valid", FAULTS, "                        valid[c] = False\n",
      "                        pass\n", T_FAULTS),
    M("faults-noise-all-channels", FAULTS, "                for c in chans:\n                    out[c] += noise[c]",
      "                for c in range(4):\n                    out[c] += noise[c]", T_FAULTS),
    M("faults-noise-scale", FAULTS, "self._rng.standard_normal(4) * a.spec.value",
      "self._rng.standard_normal(4) * a.spec.value * 1.5", T_FAULTS),
    M("faults-noise-unseeded", FAULTS, "self._rng = np.random.default_rng(seed + 7919)",
      "self._rng = np.random.default_rng()", T_FAULTS),
    M("faults-noise-ignores-seed", FAULTS, "self._rng = np.random.default_rng(seed + 7919)",
      "self._rng = np.random.default_rng(7919)", T_FAULTS),
    M("faults-saturation-one-sided", FAULTS, "out[c] = min(max(out[c], -a.spec.value), a.spec.value)",
      "out[c] = min(out[c], a.spec.value)", T_FAULTS),
    M("faults-dead-half", FAULTS, "                    out[c] = 0.0\n", "                    out[c] *= 0.5\n",
      T_FAULTS),
    M("faults-amp-targets", FAULTS, '"left": (0, 1), "right": (2, 3),\n', '"left": (0, 1), "right": (2,),\n',
      T_FAULTS),
    M("faults-sensor-targets", FAULTS, '"b": (0, 1), "s": (2, 3),', '"b": (0,), "s": (2, 3),', T_FAULTS),
    M("faults-clear-all-noop", FAULTS, "if target and a.spec.kind != target]", "if a.spec.kind != target]",
      T_FAULTS),
    M("faults-clear-kind-clears-all", FAULTS, "if target and a.spec.kind != target]", "if False]", T_FAULTS),
    M("faults-schedule-unsorted", FAULTS,
      "        self._pending.sort(key=lambda s: (self.k_apply(s.t_apply), s.id))\n", "", T_FAULTS),
    M("faults-ties-by-reverse-id", FAULTS, "key=lambda s: (self.k_apply(s.t_apply), s.id)",
      "key=lambda s: (self.k_apply(s.t_apply), -s.id)", T_FAULTS),
    M("faults-check-negative-duration", FAULTS, "if not math.isfinite(duration) or duration < 0.0:",
      "if not math.isfinite(duration):", T_FAULTS),
    M("faults-check-value-positive", FAULTS, "if kind in NEEDS_POSITIVE_VALUE and value <= 0.0:",
      "if kind in NEEDS_POSITIVE_VALUE and value < 0.0:", T_FAULTS),
    M("faults-check-target", FAULTS, "    if target not in KINDS[kind]:\n", "    if False:\n", T_FAULTS),
    M("faults-spin-down-any-support-change", LOOP,
      "if self.faults.left_failed and self.cfg.sim.spin_down_after_failure:",
      "if self.cfg.sim.spin_down_after_failure:", T_FAULTS),
    M("faults-spin-down-ignored", LOOP, "                self.plant.spin_down = True\n",
      "                pass\n", T_FAULTS),
    # ---------------------------------------------------------------- the plant node's command handling
    M("plant-free-filter", PLANT_NODE, "            if seq <= self._latest_cmd_seq or seq > self.loop.k:\n",
      "            if False:\n", T_PLANT_NODE),
    M("plant-free-future-accepted", PLANT_NODE, "if seq <= self._latest_cmd_seq or seq > self.loop.k:",
      "if seq <= self._latest_cmd_seq:", T_PLANT_NODE),
    M("plant-free-old-accepted", PLANT_NODE, "if seq <= self._latest_cmd_seq or seq > self.loop.k:",
      "if seq < self._latest_cmd_seq or seq > self.loop.k:", T_PLANT_NODE),
    M("plant-lockstep-old-accepted", PLANT_NODE, "if not self._started or seq != self.loop.k or self.loop.done:",
      "if not self._started or seq > self.loop.k or self.loop.done:", T_PLANT_NODE),
    M("plant-lockstep-future-accepted", PLANT_NODE,
      "if not self._started or seq != self.loop.k or self.loop.done:",
      "if not self._started or seq < self.loop.k or self.loop.done:", T_PLANT_NODE),
    M("plant-bad-stamp-unchecked", PLANT_NODE, "        if ns != round(seq * self._period_ns):\n",
      "        if False:\n", T_PLANT_NODE),
    M("plant-stale-uncounted", PLANT_NODE, '        self.stats["stale_commands"] += 1\n', "", T_PLANT_NODE),
    M("plant-stale-unreported", PLANT_NODE,
      '        events = self.loop.report("stale_command", f"command for sample {seq} ignored (run {state}; "',
      '        events = [] and self.loop.report("stale_command", f"command for sample {seq} ignored (run {state}; "',
      T_PLANT_NODE),
    M("plant-waits-while-stalled", PLANT_NODE,
      "if not (self._controller_dead or self.loop.faults.controller_silent(s.k)):",
      "if not self._controller_dead:", T_PLANT_NODE),
    M("plant-free-watchdog-lax", PLANT_NODE, "if age > self.cfg.sim.max_command_age and not self._controller_dead:",
      "if age > 100 * self.cfg.sim.max_command_age and not self._controller_dead:", T_PLANT_NODE),
    M("plant-bad-event-scheduled", PLANT_NODE,
      "        if reason:\n            self._publish_events([self.loop.plant_event(\"rejected_event\"",
      "        if False:\n            self._publish_events([self.loop.plant_event(\"rejected_event\"", T_PLANT_NODE),
    M("plant-applied-not-acknowledged", PLANT_NODE, "self._publish_events(s.events, applied=True)",
      "self._publish_events(s.events)", T_PLANT_NODE),
    M("plant-commands-uncounted", PLANT_NODE, '        self.stats["commands"] += 1\n', "", T_PLANT_NODE),
    M("plant-realtime-unpaced", PLANT_NODE, "            self._pacer.wait(self.loop.k)\n",
      "            pass\n", T_PLANT_NODE),
    M("plant-realtime-overruns-uncounted", PACING, "            self.overruns += 1\n",
      "            pass\n", (*T_PLANT_NODE, "tests/test_pacing.py")),
    M("plant-free-overruns-uncounted", PLANT_NODE, 'self.summary["overruns"] = int(np.sum(per > 1.5 * self.dt))',
      'self.summary["overruns"] = 0', T_PLANT_NODE),
    M("plant-jitter-max-is-p99", PLANT_NODE, '"max": float(np.max(np.abs(per - self.dt)) * 1e6),',
      '"max": float(np.percentile(np.abs(per - self.dt), 99) * 1e6),', T_PLANT_NODE),
    M("plant-leaks-a-kilobyte-per-sample", PLANT_NODE, "        self.samples_published += 1\n",
      "        self.samples_published += 1\n        self.__dict__.setdefault('_leak', []).append(bytes(1024))\n",
      ("tests/test_soak.py",)),
    M("plant-age-of-last-tick", PLANT_NODE, '"max": int(ages.max())}', '"max": int(ages[-1])}', T_PLANT_NODE),
    # ---------------------------------------------------------------- the recorder's accounting
    M("stats-gap-uncounted", STATS, "            self.gaps += 1\n", "", T_STATS),
    M("stats-missing-off-by-one", STATS, "self.missing += (seq - self.last) // step - 1",
      "self.missing += (seq - self.last) // step", T_STATS),
    M("stats-repeat-accepted", STATS, "        elif seq <= self.last:\n", "        elif seq < self.last:\n", T_STATS),
    M("stats-sensor-loss-silent", STATS, "        if s.missing or s.out_of_order:\n", "        if s.out_of_order:\n",
      T_STATS),
    M("stats-command-repeat-silent", STATS, "        if self.commands.out_of_order:\n", "        if False:\n",
      T_STATS),
    M("stats-count-mismatch-silent", STATS, "            if got != want:\n", "            if got < want - 1:\n",
      T_STATS),
    M("stats-first-sample-unchecked", STATS, "        if s.first > 0:\n", "        if s.first > 1:\n", T_STATS),
    M("stats-every-off-by-one", STATS, "(steps - 1) // max(1, decimation) + 1", "steps // max(1, decimation)",
      T_STATS),
    M("stats-commands-unexpected", STATS, '    if "commands" in summary:\n', '    if False:\n', T_STATS),
    M("stats-malformed-silent", STATS, "        if self.malformed:\n", "        if False:\n", T_STATS),
    M("stats-tap-loss-silent", STATS, "        if self.tap.missing or self.tap.out_of_order:\n",
      "        if self.tap.out_of_order:\n", T_STATS),
    M("stats-recorder-write-uncounted", RECORDER, "        messages[topic] = messages.get(topic, 0) + 1\n", "",
      T_STATS),
    M("stats-incomplete-marked-complete", RECORDER,
      'self.writer.set_custom_data("record_complete", "false" if self.problems else "true")',
      'self.writer.set_custom_data("record_complete", "true")', T_STATS),
    # ---------------------------------------------------------------- configuration validation
    M("config-preload-boundary", CONFIG, "if ntz.spring_stiffness * ntz.clearance >= ntz.magnet_force:",
      "if ntz.spring_stiffness * ntz.clearance > 1.01 * ntz.magnet_force:", T_CONFIG),
    M("config-schedule-lengths", CONFIG, "        if len(getattr(fail, name)) != n:\n", "        if False:\n",
      T_CONFIG),
    M("config-schedule-negative-time", CONFIG, '        if ev["time"] < 0.0:\n', "        if False:\n", T_CONFIG),
    M("config-failure-unchecked", CONFIG,
      '        reason = check_failure(ev["kind"], ev["target"], ev["duration"], ev["value"])\n',
      '        reason = ""\n', T_CONFIG),
    M("config-nan-accepted", CONFIG, "        if not math.isfinite(float(value)):\n", "        if False:\n", T_CONFIG),
    M("config-bool-as-number", CONFIG,
      "        if isinstance(value, bool) or not isinstance(value, (int, float)):\n",
      "        if not isinstance(value, (int, float)):\n", T_CONFIG),
    M("config-bool-as-int", CONFIG, "        if isinstance(value, bool) or not isinstance(value, int):\n",
      "        if not isinstance(value, int):\n", T_CONFIG),
    M("config-list-elements-unchecked", CONFIG, "            if elem_is_str and not isinstance(v, str):\n",
      "            if False:\n", T_CONFIG),
    M("config-unknown-key-accepted", CONFIG,
      "        if spec is None:\n            raise self.unknown(key, value, source)\n",
      "        if spec is None:\n            return value  # type: ignore[return-value]\n", T_CONFIG),
    M("config-delay-range", CONFIG, '_int_range("sim.delay_samples", self.delay_samples, 0, 16)',
      '_int_range("sim.delay_samples", self.delay_samples, 0, 1000)', T_CONFIG),
    M("config-rate-cap", CONFIG, "        if self.rate_hz > 1.0e8:\n", "        if False:\n", T_CONFIG),
    M("config-enum-unchecked", CONFIG, '        one_of("sim.time_mode", self.time_mode, TIME_MODES)\n', "", T_CONFIG),
    M("config-foreign-swallows-own", CONFIG,
      "return key.startswith(tuple(f\"{p}.\" for p in self.foreign)) and key not in self._specs",
      "return key.startswith(tuple(f\"{p}.\" for p in self.foreign))", T_CONFIG),
    M("config-positive-admits-zero", PARAMS, "    if _finite(name, value) <= 0.0:\n",
      "    if _finite(name, value) < 0.0:\n", T_CONFIG),
    M("config-non-negative-admits-negative", PARAMS, "    if _finite(name, value) < 0.0:\n",
      "    if _finite(name, value) < -1.0:\n", T_CONFIG),
    M("config-range-top-open", PARAMS, "    if not lo <= v <= hi:\n", "    if not lo <= v <= 1.01 * hi:\n", T_CONFIG),
    M("config-range-bottom-open", PARAMS, "    if not lo <= v <= hi:\n", "    if not lo - 1.0 <= v <= hi:\n", T_CONFIG),
    M("config-sensor-beyond-amb", PARAMS, "        if self.ls > self.la:\n", "        if self.ls > 2 * self.la:\n",
      T_CONFIG),
    M("config-magnet-gap-equal-clearance", PARAMS, "        if self.magnet_gap <= self.clearance:\n",
      "        if self.magnet_gap < self.clearance:\n", T_CONFIG),
    M("config-choice-unchecked", PARAMS, "    if value not in choices:\n", "    if False:\n", T_CONFIG),
    M("config-substeps-unchecked", CONFIG, "    if n > MAX_AUTO_SUBSTEPS:\n", "    if False:\n", T_CONFIG),
    M("config-substeps-screen-only", CONFIG, "    if math.isfinite(w) and w / rate / 0.4 <= MAX_AUTO_SUBSTEPS / 4:",
      "    if True:", T_CONFIG),
    # ---------------------------------------------------------------- network confinement
    M("env-forces-subnet", ENV, '    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")\n',
      '    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"\n', T_ENV),
    M("env-overwrites-user", ENV, '    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")\n',
      '    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"\n', T_ENV),
    M("env-point-overwrites-user", POINT, "    env = apply_ros_env_defaults(dict(os.environ, ",
      '    env = apply_ros_env_defaults(dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ', T_ENV),
]


def copy_repository(dest: Path) -> None:
    """The files git knows (tracked and untracked, not ignored) and the numba caches, timestamps kept."""
    listed = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-co", "--exclude-standard", "-z"], check=True,
                            capture_output=True).stdout.decode().split("\0")
    files = [f for f in listed if f and (ROOT / f).is_file()]
    files += [str(p.relative_to(ROOT)) for pattern in ("*.nbi", "*.nbc")
              for p in ROOT.glob(f"*/**/__pycache__/{pattern}") if ".venv" not in p.parts]
    for rel in files:
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, target)


def environment(copy: Path) -> dict[str, str]:
    env = dict(os.environ)
    paths = [str(copy / d) if d else str(copy) for d in PACKAGE_DIRS]
    env["PYTHONPATH"] = os.pathsep.join([*paths, *filter(None, [env.get("PYTHONPATH", "")])])
    return env


def check_imports(copy: Path, env: dict[str, str]) -> None:
    """Every mutated module must come from the copy, not from the working tree."""
    modules = ["ntzcb_sim_node.core.faults", "ntzcb_sim_node.core.loop", "ntzcb_sim_node.plant_node",
               "ntzcb_sil.bag.record_stats", "ntzcb_sil.bag.recorder", "ntzcb_sim_node.core.config",
               "ntzcb_sim_node.core.params", "ntzcb_sim_node.ros.env", "ntzcb_sil.studies.point",
               "amb_controller_node.core.loop"]
    code = "import importlib, sys\nfor m in sys.argv[1:]:\n    print(importlib.import_module(m).__file__)\n"
    out = subprocess.run([sys.executable, "-c", code, *modules], cwd=copy, env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    outside = [f for f in out if not Path(f).resolve().is_relative_to(copy.resolve())]
    if outside or len(out) != len(modules):
        raise SystemExit(f"mutants: the copy's modules are not the ones imported: {outside or out}")


def pytest(copy: Path, env: dict[str, str], tests: tuple[str, ...], timeout: float) -> tuple[str, str, float]:
    """(outcome, first failing test, seconds): outcome passed | failed | timeout | error."""
    t0 = time.monotonic()
    report = copy / ".mutants-junit.xml"
    report.unlink(missing_ok=True)
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", f"--junitxml={report}", *tests]
    try:
        proc = subprocess.run(cmd, cwd=copy, env=env, capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return "timeout", "", time.monotonic() - t0
    seconds = time.monotonic() - t0
    outcome = {0: "passed", 1: "failed"}.get(proc.returncode, "error")
    if outcome == "error":
        tail = (proc.stdout + proc.stderr).strip().splitlines()[-3:]
        return outcome, " | ".join(tail), seconds
    return outcome, first_failure(report) if outcome == "failed" else "", seconds


def first_failure(report: Path) -> str:
    """The node id of the first failed test in a JUnit XML report ("" if none)."""
    try:
        root = ElementTree.parse(report).getroot()
    except (OSError, ElementTree.ParseError):
        return ""
    for case in root.iter("testcase"):
        if case.find("failure") is not None or case.find("error") is not None:
            module = case.get("classname", "").replace(".", "/")
            return f"{module}.py::{case.get('name', '')}"
    return ""


@dataclass
class Result:
    id: str
    path: str
    status: str  # killed | survived | survived (explained) | flaky | stale
    by: str  # the first test that failed (killed), or the reason (survived, explained)
    seconds: float


def _mutated(m: Mutant, copy: Path, env: dict[str, str], tests: tuple[str, ...],
             timeout: float) -> tuple[str, str, float]:
    path = copy / m.path
    source = path.read_text()
    stamp = path.stat()
    try:
        path.write_text(source.replace(m.original, m.replacement))
        return pytest(copy, env, tests, timeout)
    finally:
        path.write_text(source)
        os.utime(path, ns=(stamp.st_atime_ns, stamp.st_mtime_ns))


def run_mutant(m: Mutant, copy: Path, env: dict[str, str], timeout: float) -> Result:
    """Apply, run the tests, restore. A kill is confirmed: the failing test fails again with the mutant and
    passes without it. A test that does not (a flake under load) is deselected and the mutant tried again."""
    count = (copy / m.path).read_text().count(m.original)
    if count != 1:
        return Result(m.id, m.path, "stale", f"snippet found {count} times", 0.0)
    total = 0.0
    flakes: list[str] = []
    for _attempt in range(3):
        deselect = tuple(a for t in flakes for a in ("--deselect", t))
        outcome, by, seconds = _mutated(m, copy, env, (*m.tests, *deselect), timeout)
        total += seconds
        if outcome == "passed":
            status = "survived (explained)" if m.survives else "survived"
            return Result(m.id, m.path, status, m.survives + (f" [flaky: {', '.join(flakes)}]" if flakes else ""),
                          total)
        if outcome != "failed" or not by:  # a timeout or an error (e.g. the mutant breaks an import): killed
            return Result(m.id, m.path, "killed", f"{outcome}: {by}", total)
        again, _, seconds = _mutated(m, copy, env, (by,), timeout)
        total += seconds
        clean, _, seconds = pytest(copy, env, (by,), timeout)
        total += seconds
        if again != "passed" and clean == "passed":
            return Result(m.id, m.path, "killed", by + (f" [flaky before: {', '.join(flakes)}]" if flakes else ""),
                          total)
        flakes.append(by)
    return Result(m.id, m.path, "flaky", f"no confirmed kill; flaky: {', '.join(flakes)}", total)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--check", action="store_true", help="check that every mutant applies (its snippet is there once)")
    ap.add_argument("--only", nargs="+", default=[], help="mutant ids")
    ap.add_argument("--group", nargs="+", default=[], help="groups: faults plant stats config env")
    ap.add_argument("--timeout", type=float, default=1200.0, help="wall seconds per mutant (a hang counts as killed)")
    ap.add_argument("--out", type=Path, help="write the results as JSON")
    ap.add_argument("--keep", action="store_true", help="keep the copy of the repository")
    ap.add_argument("--tests", nargs="+", default=[], help="run these tests instead of each mutant's own")
    ap.add_argument("--no-baseline", action="store_true", help="skip the run of the tests on the unmutated copy")
    args = ap.parse_args(argv)
    chosen = [m for m in MUTANTS if (not args.only or m.id in args.only) and (not args.group or m.group in args.group)]
    if args.tests:
        chosen = [replace(m, tests=tuple(args.tests)) for m in chosen]
    unknown = set(args.only) - {m.id for m in MUTANTS}
    if unknown:
        ap.error(f"unknown mutant ids: {sorted(unknown)}")
    if args.check:
        stale = [f"{m.id}: {m.path} holds its snippet {(ROOT / m.path).read_text().count(m.original)} times"
                 for m in chosen if (ROOT / m.path).read_text().count(m.original) != 1]
        print("\n".join(stale) or f"all {len(chosen)} mutants apply")
        return 1 if stale else 0
    if args.list:
        for m in chosen:
            print(f"{m.id:40s} {m.path}  [{', '.join(Path(t).stem for t in m.tests)}]"
                  + (f"  (survives: {m.survives})" if m.survives else ""))
        return 0
    copy = Path(tempfile.mkdtemp(prefix="ntzcb-mutants-"))
    results: list[Result] = []
    try:
        copy_repository(copy)
        env = environment(copy)
        check_imports(copy, env)
        baseline = sorted({t for m in chosen for t in m.tests})
        if not args.no_baseline:
            for _attempt in range(2):  # once more if a test flaked
                outcome, by, seconds = pytest(copy, env, tuple(baseline), args.timeout * 2)
                print(f"baseline ({len(baseline)} test files, unmutated copy): {outcome} in {seconds:.0f} s"
                      + (f" ({by})" if by else ""), flush=True)
                if outcome == "passed":
                    break
            if outcome != "passed":
                print(f"mutants: the unmutated tests do not pass ({by}); fix that first", file=sys.stderr)
                return 1
        for i, m in enumerate(chosen, 1):
            r = run_mutant(m, copy, env, args.timeout)
            results.append(r)
            print(f"[{i}/{len(chosen)}] {r.status:21s} {m.id:40s} {r.seconds:6.0f} s  {r.by}", flush=True)
    finally:
        if args.keep:
            print(f"copy kept: {copy}")
        else:
            shutil.rmtree(copy, ignore_errors=True)
    counts = {s: sum(r.status == s for r in results)
              for s in ("killed", "survived", "survived (explained)", "flaky", "stale")}
    print(f"mutants {len(results)}: " + ", ".join(f"{n} {s}" for s, n in counts.items()))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"counts": counts, "results": [asdict(r) for r in results]}, indent=2))
    return 1 if counts["survived"] or counts["stale"] or counts["flaky"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
