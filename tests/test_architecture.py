"""The dependency order of the source tree, checked on every import statement (also the lazy ones).

``msgs_config`` <- ``ntzcb_sim_node`` (plant) <- ``amb_controller_node`` (controller) <- ``ntzcb_sil`` (system):
no module imports a package above its own. The physics and control cores import no rclpy, and inside
``ntzcb_sil`` each subpackage imports only the subpackages its ``__init__`` docstring names.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LEVEL = {"msgs_config": 0, "ntzcb_sim_node": 1, "amb_controller_node": 2, "ntzcb_sil": 3}
SOURCES = {
    "ntzcb_sim_node": ROOT / "ntzcb_sim_node" / "ntzcb_sim_node",
    "amb_controller_node": ROOT / "amb_controller_node" / "amb_controller_node",
    "ntzcb_sil": ROOT / "ntzcb_sil",
}
# ntzcb_sil subpackage -> the ntzcb_sil subpackages it may import (cli may import all of them)
SIL_ALLOWED = {
    "run": {"run", "bag"},
    "bag": {"bag", "run"},
    "replay": {"replay", "run", "bag"},
    "analysis": {"analysis", "run"},
    "report": {"report", "bag", "analysis", "run"},
    "studies": {"studies", "run", "bag", "analysis"},
    "bench": {"bench", "run"},
    "conformance": {"conformance", "run", "bag", "analysis"},
}


def _modules() -> list[tuple[str, Path]]:
    out = []
    for pkg, base in SOURCES.items():
        for f in sorted(base.rglob("*.py")):
            rel = f.relative_to(base).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            out.append((".".join([pkg, *parts]), f))
    return out


def _imports(module: str, path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_pkg else 0)]
                name = ".".join([*base, node.module] if node.module else base)
            else:
                name = node.module or ""
            out.append((node.lineno, name))
            out += [(node.lineno, f"{name}.{a.name}") for a in node.names]
    return out


MODULES = _modules()


def test_the_tree_is_scanned() -> None:
    names = {m for m, _ in MODULES}
    assert {"ntzcb_sim_node.core.plant", "amb_controller_node.core.pid", "ntzcb_sil.run.graph"} <= names
    assert len(names) > 60


def test_no_upward_import() -> None:
    bad = []
    for module, path in MODULES:
        own = LEVEL[module.split(".")[0]]
        for line, name in _imports(module, path):
            top = name.split(".")[0]
            if top in LEVEL and LEVEL[top] > own:
                bad.append(f"{path.relative_to(ROOT)}:{line}: {module} imports {name}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("core", ["ntzcb_sim_node.core", "amb_controller_node.core"])
def test_cores_import_no_ros(core: str) -> None:
    bad = [f"{path.relative_to(ROOT)}:{line}: {name}" for module, path in MODULES if module.startswith(core)
           for line, name in _imports(module, path)
           if name.split(".")[0] in ("rclpy", "msgs_config", "rosgraph_msgs", "builtin_interfaces", "rcl_interfaces")
           or name.startswith(("ntzcb_sim_node.ros", "ntzcb_sim_node.plant_node", "ntzcb_sim_node.failure_injector"))]
    assert not bad, "\n".join(bad)


def test_system_subpackages_import_what_they_declare() -> None:
    bad = []
    for module, path in MODULES:
        parts = module.split(".")
        if parts[0] != "ntzcb_sil" or len(parts) < 3:
            continue
        allowed = SIL_ALLOWED[parts[1]]
        for line, name in _imports(module, path):
            np_ = name.split(".")
            if np_[0] == "ntzcb_sil" and len(np_) > 1 and np_[1] != "cli" and np_[1] not in allowed:
                bad.append(f"{path.relative_to(ROOT)}:{line}: {module} imports {name}")
            if np_[0] == "ntzcb_sil" and len(np_) > 1 and np_[1] == "cli":
                bad.append(f"{path.relative_to(ROOT)}:{line}: {module} imports the CLI")
    assert not bad, "\n".join(bad)


def test_the_check_bites() -> None:
    """The scanner sees a relative upward import and a lazy import inside a function."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "x.py"
        f.write_text("def f():\n    from amb_controller_node.core import pid\n    from ..ros import util\n")
        names = [n for _, n in _imports("ntzcb_sim_node.core.x", f)]
    assert "amb_controller_node.core.pid" in names and "ntzcb_sim_node.ros.util" in names


def test_the_repository_stands_alone() -> None:
    """No tracked file points into the team's workspace folder beside the repository."""
    import subprocess

    files = subprocess.run(["git", "-C", str(ROOT), "ls-files"], capture_output=True, text=True, check=True)
    bad = []
    for rel in files.stdout.split():
        path = ROOT / rel
        if path.suffix in (".png", ".mcap", ".db3") or not path.is_file():
            continue
        text = path.read_text(errors="replace")
        if ("shared" + "/paper") in text or ("shared" + "/notes") in text or ("../" + "shared") in text:
            bad.append(rel)
    assert not bad, bad
