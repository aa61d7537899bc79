"""ntzcb-sil: orchestration (scenarios, the `ntzcb-sil` command, recording and reports)."""
