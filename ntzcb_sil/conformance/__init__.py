"""``ntzcb-sil conformance "COMMAND"``: a short battery of runs against a user's controller (the contract of
docs/controller-contract.md) and a pass/fail table with the reason for each failure. May import
``ntzcb_sil.run`` (to run the graph with the user's controller), ``ntzcb_sil.bag`` (to read the bags) and
``ntzcb_sil.analysis`` (the clearances the rotor is held within)."""
