"""A user's controller in the loop (``ntzcb-sil run SCENARIO --controller "COMMAND"``): the command, its
check before anything runs, and what it is handed.

The command (``shlex.split`` of ``COMMAND``) is started in place of our controller executable, with
``--ros-args --params-file PARAMS`` appended (the run's one parameters file, every parameter of the run under
``/**``), in the run's ROS domain (``ROS_DOMAIN_ID``), and with the essentials in environment variables so
that a controller need not parse YAML (:data:`ENV_PARAMS_FILE`, :data:`ENV_RUN_ID`, :data:`ENV_RATE_HZ`,
:data:`ENV_DURATION`, :data:`ENV_INITIAL_SUPPORT`).
Everything else of the run is unchanged; docs/controller-contract.md is what the controller must do.
"""

from __future__ import annotations

import os
import shlex
import shutil
from collections.abc import Sequence
from pathlib import Path

from ntzcb_sim_node.core.config import ConfigError, Value

ENV_PARAMS_FILE = "NTZCB_PARAMS_FILE"  # the run's --params-file (YAML, every parameter under /**)
ENV_RUN_ID = "NTZCB_RUN_ID"  # sim.run_id: the header.frame_id of every message of the run
ENV_RATE_HZ = "NTZCB_RATE_HZ"  # controller.rate_hz [Hz]: the plant samples at this rate
ENV_DURATION = "NTZCB_DURATION"  # sim.duration [simulated s]
ENV_INITIAL_SUPPORT = "NTZCB_INITIAL_SUPPORT"  # sim.initial_support: levitated (both AMBs) | ntzcb (left end caught)
OPTION = "--controller"


def controller_argv(command: str | Sequence[str]) -> list[str]:
    """The argv of a controller command (a string is split like a shell does), checked: it must name an
    executable file (a bare name is looked up on ``PATH``). A ``ConfigError`` naming ``--controller``
    otherwise, before anything runs."""
    text = command if isinstance(command, str) else shlex.join(command)
    try:
        argv = shlex.split(command) if isinstance(command, str) else [str(a) for a in command]
    except ValueError as e:
        raise ConfigError(OPTION, text, f"is not a command line ({e})", "command line") from None
    if not argv or not argv[0]:
        raise ConfigError(OPTION, text, "must name an executable (it is empty)", "command line")
    exe = argv[0]
    if os.sep not in exe:
        found = shutil.which(exe)
        if found is None:
            raise ConfigError(OPTION, text, f"must name an executable: {exe!r} is not found on PATH",
                              "command line")
        return argv
    path = Path(exe)
    if not path.exists():
        raise ConfigError(OPTION, text, f"must name an executable: {exe} does not exist", "command line")
    if path.is_dir() or not os.access(path, os.X_OK):
        raise ConfigError(OPTION, text, f"must name an executable: {exe} is not executable (chmod +x, or start "
                          "it through its interpreter, e.g. \"python3 SCRIPT\")", "command line")
    return argv


def checked_controller(command: str | Sequence[str], in_process: bool = False) -> list[str]:
    """:func:`controller_argv`, refused with ``in_process`` (a user's controller is a process of its own): the one
    check of ``run``, ``run_graph`` and ``grade``, before anything runs."""
    if in_process:
        text = command if isinstance(command, str) else shlex.join(command)
        raise ConfigError(OPTION, text, "runs the controller as a process of its own: not with --in-process",
                          "command line")
    return controller_argv(command)


def controller_env(flat: dict[str, Value], params_path: Path) -> dict[str, str]:
    """The environment variables handed to a user's controller (besides ``ROS_DOMAIN_ID``)."""
    return {ENV_PARAMS_FILE: str(params_path), ENV_RUN_ID: str(flat["sim.run_id"]),
            ENV_RATE_HZ: repr(float(flat["controller.rate_hz"])),  # type: ignore[arg-type]
            ENV_DURATION: repr(float(flat["sim.duration"])),  # type: ignore[arg-type]
            ENV_INITIAL_SUPPORT: str(flat["sim.initial_support"])}


def process_argv(controller: Sequence[str], params_path: Path) -> list[str]:
    """What is started: the user's argv with the run's ROS arguments appended."""
    return [*controller, "--ros-args", "--params-file", str(params_path)]
