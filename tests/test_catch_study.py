"""ntzcb-sil catch-study on a reduced grid: it writes the figures, the data and a document whose numbers are the
runs' drop metrics, with a repeat command for every case."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from ntzcb_sil.studies import catch_study as cs

pytestmark = pytest.mark.timeout(600)


def test_a_reduced_catch_study_writes_its_document_figures_and_data(tmp_path: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cs, "SPEEDS", (30000.0,))
    monkeypatch.setattr(cs, "DURATION", 0.15)
    monkeypatch.setattr(cs, "SENSITIVITY", {})
    out, doc = tmp_path / "figures", tmp_path / "catch-comparison.md"
    args = argparse.Namespace(out=out, doc=doc, no_doc=False, jobs=1)
    assert cs.cmd_catch_study(args) == 0
    text = doc.read_text()
    figures = [line for line in text.splitlines() if line.startswith("![")]
    assert len(figures) >= 2
    for line in figures:
        assert (doc.parent / line.split("(", 1)[1].rstrip(")")).is_file()
    data = json.loads((out / "catch_study.json").read_text())
    assert len(data) == len(cs.CATCHERS)
    by_case = {d["case"]: d for d in data}
    ntz = by_case["NTZCB (paper) @ 30 kr/min"]["metrics"]
    conv = by_case["conventional, μ = 0.1 @ 30 kr/min"]["metrics"]
    assert ntz["peak_contact_force_N"] > 1000.0 and conv["peak_contact_force_N"] > 100.0  # both caught the rotor
    assert conv["max_excursion_um"] > 240.0 > ntz["max_excursion_um"]  # fallen through the 250 µm clearance
    assert f"| {ntz['peak_contact_force_N']:.0f} (" in text  # the table shows the run's own number
    for d in data:  # every number has its repeat command and its half-step twin
        assert d["command"].startswith("ntzcb-sil run amb_failure --in-process")
        assert "sim.contacts_always" in d["command"]
        assert d["finer"]["peak_contact_force_N"] == pytest.approx(d["metrics"]["peak_contact_force_N"], rel=0.05)


def test_the_catch_study_on_a_dask_cluster_gives_the_local_numbers(monkeypatch: pytest.MonkeyPatch) -> None:
    """``--scheduler``: the cases run as Dask tasks on worker processes (which import the module afresh: a case
    carries its duration) and give the local run's metrics to the bit."""
    pytest.importorskip("distributed")
    monkeypatch.setattr(cs, "SPEEDS", (30000.0,))
    monkeypatch.setattr(cs, "DURATION", 0.08)
    monkeypatch.setattr(cs, "SENSITIVITY", {})
    monkeypatch.setattr(cs, "CATCHERS", {k: v for k, v in cs.CATCHERS.items() if k.startswith("conventional, μ = 0.1")})
    local = cs.run_study(jobs=1)
    remote = cs.run_study(jobs=1, scheduler="local")
    assert [r.case for r in remote] == [r.case for r in local] and len(local) == 1
    assert local[0].metrics["peak_contact_force_N"] > 100.0  # the rotor was caught: not an empty result
    assert remote[0].metrics == local[0].metrics and remote[0].finer == local[0].finer
    assert remote[0].case.duration == 0.08
