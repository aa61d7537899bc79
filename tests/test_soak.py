"""Short version of benchmarks/soak.py (the 60 s soak is run outside `make test`): 0.5 simulated seconds,
recorded, zero lost messages, every event in the bag, memory flat."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import pytest

from ntzcb_sil.bag.read import read_bag
from scripts import load_script

# RSS growth allowed over the 10,000 samples: 4 MB is 400 bytes per sample (one small object kept per sample
# fails it); the 60 s soak measures 2-4 MB per simulated minute, ~3 bytes per sample (docs/reliability.md).
MAX_GROWTH_MB = 4.0


def _soak() -> ModuleType:
    return load_script("benchmarks/soak.py")


@pytest.mark.timeout(180)
def test_soak_smoke_zero_loss_every_event_and_flat_memory(ros_domain: int, tmp_path: Path) -> None:
    # RSS every 20 ms: the run's wall time is 0.2-1 s (the loop at 0.5-2.5x real time), so >= 3 samples fall in it
    # however fast the machine runs it (at 0.1 s a 0.44 s run had only 2)
    out = _soak().run_soak(sim_seconds=0.5, period=0.02, keep_bag=tmp_path / "bag")
    assert out["ok"], out["run_problems"]
    assert out["steps"] == 10000 and out["stopped"] == "duration"
    assert out["lost_total"] == 0 and set(out["lost_messages"].values()) == {0}
    assert out["messages_recorded"]["/sensors/displacement"] == 10000
    # The events of the run, each once: the scheduled failure, the injector's armed schedule, the plant's
    # application of the failure at 0.1 s (0.2 x the duration), its run_complete at the end.
    events = read_bag(tmp_path / "bag", with_states=False).events
    assert out["events"] == len(events)
    kinds = [(e["kind"], e["source"]) for e in events]
    for kind in [("left_amb_failure", "schedule"), ("armed", "injector"), ("left_amb_failure", "plant"),
                 ("run_complete", "plant")]:
        assert kinds.count(kind) == 1, kinds
    applied = next(e for e in events if e["kind"] == "left_amb_failure" and e["source"] == "plant")
    assert applied["t_apply"] == pytest.approx(0.1, abs=1e-12)
    assert next(e for e in events if e["kind"] == "run_complete")["t_apply"] == pytest.approx(0.5, abs=1e-12)
    mem = out["memory"]["run_command"]
    assert out["rss_samples"] >= 3, out["rss_samples"]  # sampled during the run, not just once
    assert 0.0 < mem["rss_start_mb"] <= mem["rss_max_mb"] and mem["rss_end_mb"] > 0.0
    assert mem["rss_max_mb"] - mem["rss_start_mb"] <= MAX_GROWTH_MB, mem
    assert mem["rss_end_mb"] - mem["rss_start_mb"] <= MAX_GROWTH_MB, mem
