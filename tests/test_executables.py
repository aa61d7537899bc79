"""The ros2-run executables (lib/<pkg>/<exe>) start and end cleanly (exit 0) on SIGINT and SIGTERM."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix

pytestmark = pytest.mark.timeout(120)

READY = {
    ("ntzcb_sim_node", "plant"): "plant ready",
    ("amb_controller_node", "controller"): "closed loop at",
    ("ntzcb_sim_node", "failure_injector"): "armed with",
}


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize(("pkg", "exe"), list(READY), ids=[e for _, e in READY])
def test_executable_clean_shutdown(pkg: str, exe: str, sig: signal.Signals, ros_domain: int,
                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)
    path = Path(get_package_prefix(pkg)) / "lib" / pkg / exe
    proc = subprocess.Popen([str(path), "--ros-args", "-p", "rotor.speed_rpm:=10000"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, env=dict(os.environ))
    lines: list[str] = []

    def read() -> None:
        assert proc.stdout is not None
        for raw in proc.stdout:
            lines.append(raw.decode(errors="replace"))

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 60
        while not any(READY[(pkg, exe)] in ln for ln in lines):
            assert proc.poll() is None, f"{exe} exited early: {''.join(lines)}"
            assert time.monotonic() < deadline, f"{exe} not ready: {''.join(lines)}"
            time.sleep(0.02)
        proc.send_signal(sig)
        code = proc.wait(timeout=20)
        reader.join(timeout=10)
        assert code == 0, f"{exe} exit code {code} after {sig.name}: {''.join(lines)}"
        assert "Traceback" not in "".join(lines)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
