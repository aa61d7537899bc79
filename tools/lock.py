"""Regenerate requirements.lock from the venv (``make lock``).

``pip freeze`` also lists the distributions that the ROS wheels carry inside them (``rclpy``, ``std_msgs``,
... from their egg-info) and our own built ``msgs_config``: those are not on PyPI and are dropped; the
``ros-*`` wheel that carries each stays pinned.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

OUT = Path(__file__).resolve().parent.parent / "requirements.lock"


def norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def main() -> None:
    lines = subprocess.run([sys.executable, "-m", "pip", "freeze", "--all", "--exclude-editable"],
                           capture_output=True, text=True, check=True).stdout.splitlines()
    pins = [ln for ln in lines if "==" in ln and not ln.startswith(("-e", "pip=="))]
    names = {norm(ln.split("==")[0]) for ln in pins}
    keep = [ln for ln in pins
            if not (f"ros-{norm(ln.split('==')[0])}" in names or norm(ln.split("==")[0]) == "msgs-config")]
    OUT.write_text("# Full pinned environment (pip freeze of requirements.in, minus the distributions the ROS\n"
                   "# wheels carry inside them). Regenerate: make lock\n" + "\n".join(keep) + "\n")
    print(f"wrote {OUT} ({len(keep)} pins)")


if __name__ == "__main__":
    main()
