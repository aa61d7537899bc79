#!/usr/bin/env bash
# One-line, actionable errors for a machine that cannot build the project.
py=${PYTHON:-python3}
if ! command -v "$py" >/dev/null 2>&1; then echo "error: $py not found: ntzcb-sil needs Python 3.11" >&2; exit 1; fi
ver=$("$py" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)
if [ -z "$ver" ]; then echo "error: $py does not run: ntzcb-sil needs Python 3.11; set PYTHON=python3.11" >&2; exit 1; fi
if [ "$ver" != "3.11" ]; then echo "error: $py is Python $ver; ntzcb-sil needs Python 3.11 (the ROS 2 Kilted wheels are cp311); set PYTHON=python3.11" >&2; exit 1; fi
if ! "$py" -c 'import venv, ensurepip' >/dev/null 2>&1; then echo "error: $py lacks venv/ensurepip (install python3.11-venv)" >&2; exit 1; fi
for tool in cmake gcc g++ make; do
  if ! command -v "$tool" >/dev/null 2>&1; then echo "error: $tool not found: ntzcb-sil builds its ROS 2 interfaces with cmake and a C/C++ compiler (install $tool)" >&2; exit 1; fi
done
exit 0
