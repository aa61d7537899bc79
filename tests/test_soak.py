"""Short version of benchmarks/soak.py (the 60 s soak is run outside `make test`): 0.5 simulated seconds,
recorded, zero lost messages, memory figures reported."""

from __future__ import annotations

from types import ModuleType

import pytest

from scripts import load_script


def _soak() -> ModuleType:
    return load_script("benchmarks/soak.py")


@pytest.mark.timeout(120)
def test_soak_smoke_zero_loss_and_memory_reported(ros_domain: int) -> None:
    out = _soak().run_soak(sim_seconds=0.5, period=0.1)
    assert out["ok"], out["run_problems"]
    assert out["steps"] == 10000 and out["stopped"] == "duration"
    assert out["lost_total"] == 0 and set(out["lost_messages"].values()) == {0}
    assert out["messages_recorded"]["/sensors/displacement"] == 10000
    assert out["events"] >= 3  # the scheduled failure, armed, its application, run_complete
    mem = out["memory"]["run_command"]
    assert 0.0 < mem["rss_start_mb"] <= mem["rss_max_mb"] and mem["rss_end_mb"] > 0.0
