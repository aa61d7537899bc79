"""``ros2 run``-style resolution: every executable sits at <prefix>/lib/<pkg>/<exe> of AMENT_PREFIX_PATH."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix, get_package_share_directory

EXECUTABLES = [
    ("ntzcb_sim_node", "plant"),
    ("ntzcb_sim_node", "failure_injector"),
    ("amb_controller_node", "controller"),
]


@pytest.fixture(autouse=True)
def _ament_prefix(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)


@pytest.mark.parametrize(("pkg", "exe"), EXECUTABLES)
def test_executable_resolves(pkg: str, exe: str) -> None:
    prefix = Path(get_package_prefix(pkg))
    assert prefix == Path(sys.prefix)
    path = prefix / "lib" / pkg / exe
    assert path.is_file(), path
    assert os.access(path, os.X_OK), f"{path} is not executable"
    first = path.read_text().splitlines()[0]
    assert first.startswith("#!") and Path(first[2:]).exists(), first


@pytest.mark.parametrize("pkg", ["ntzcb_sim_node", "amb_controller_node", "msgs_config"])
def test_package_share(pkg: str) -> None:
    share = Path(get_package_share_directory(pkg))
    assert (share / "package.xml").is_file()
    assert f"<name>{pkg}</name>" in (share / "package.xml").read_text()


def test_msgs_config_ships_parameter_sets() -> None:
    share = Path(get_package_share_directory("msgs_config"))
    assert sorted(p.name for p in (share / "scenarios").glob("*.yaml")), "no scenario files installed"
    assert (share / "config" / "paper_defaults.yaml").is_file()
