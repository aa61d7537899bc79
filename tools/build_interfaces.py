"""Build the ``msgs_config`` interface package with plain cmake and install it into the venv.

The ROS 2 message wheels export CMake files that hard-code the wheel builder's Python and NumPy
include directories (``/opt/python/cp311-cp311/...``). This script rewrites them to the venv's own
directories first, then configures, builds and installs ``msgs_config`` into the venv prefix, where
the generated Python package imports with no extra environment.

Usage: ``python tools/build_interfaces.py [--build-dir DIR]`` (run with the venv's Python).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BUILDER_PREFIX = re.compile(r"/opt/python/cp3\d+-cp3\d+[^\"; )]*")


def fail(msg: str) -> None:
    print(f"build_interfaces: error: {msg}", file=sys.stderr)
    raise SystemExit(1)


def fix_exported_cmake(prefix: Path) -> int:
    """Rewrite the builder's Python/NumPy include paths in the exported CMake files; return files changed."""
    import numpy

    py_inc = sysconfig.get_paths()["include"]
    np_inc = numpy.get_include()

    def repl(m: re.Match[str]) -> str:
        path = m.group(0)
        if "numpy" in path:
            return np_inc
        if path.rstrip("/").endswith(("include/python3.11", "include/python3.12", "include/python3.10")):
            return py_inc
        return path

    changed = 0
    for f in sorted((prefix / "share").glob("*/cmake/*.cmake")):
        text = f.read_text()
        if "/opt/python/" not in text:
            continue
        new = BUILDER_PREFIX.sub(repl, text)
        if new != text:
            f.write_text(new)
            changed += 1
    return changed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build-dir", default=str(ROOT / "build" / "msgs_config"))
    args = ap.parse_args()

    prefix = Path(sys.prefix)
    if prefix == Path(sys.base_prefix):
        fail("run this with the project's venv Python (.venv/bin/python), not the system one")
    found = shutil.which("cmake")
    if found is None:
        fail("cmake not found on PATH (install cmake >= 3.16)")
    cmake: str = str(found)
    n = fix_exported_cmake(prefix)
    print(f"build_interfaces: corrected builder include paths in {n} exported CMake file(s)")

    build = Path(args.build_dir)
    build.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    env["CMAKE_PREFIX_PATH"] = str(prefix)
    env["AMENT_PREFIX_PATH"] = str(prefix)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    cfg = [
        cmake,
        "-S",
        str(ROOT / "msgs_config"),
        "-B",
        str(build),
        f"-DCMAKE_INSTALL_PREFIX={prefix}",
        f"-DPython3_EXECUTABLE={sys.executable}",
        "-DCMAKE_BUILD_TYPE=Release",
        "-DBUILD_TESTING=OFF",
    ]
    jobs = str(os.cpu_count() or 2)
    for cmd in (cfg, [cmake, "--build", str(build), "-j", jobs], [cmake, "--install", str(build)]):
        r = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        if r.returncode != 0:
            sys.stderr.write(r.stdout[-6000:])
            fail(f"command failed ({r.returncode}): {' '.join(cmd)}")
    print(f"build_interfaces: installed msgs_config into {prefix}")


if __name__ == "__main__":
    main()
