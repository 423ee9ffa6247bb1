"""The report says where the gas temperatures come from (issue 14: mu as each code defines it)."""

import snapcheck


def test_swift_isothermal_temperatures_are_traced_to_the_equation_of_state_and_swifts_mu(fixture_file):
    s = snapcheck.audit(fixture_file("swift/coldbox_hmin_large_0004.hdf5"), quick=True).snapshots[0]
    (note,) = [n for n in s.notes if n.startswith("gas temperatures:")]
    assert "isothermal equation of state" in note and "neutral 4/(1+3 X_H) = 1.2285" in note
    assert note in s.summary()["notes"]


def test_gadget4_temperatures_name_the_mu_assumed_without_electron_abundances(fixture_file):
    s = snapcheck.audit(fixture_file("gadget4/runC_isothermal_gasfof/snapshot_008.hdf5"), quick=True).snapshots[0]
    (note,) = [n for n in s.notes if n.startswith("gas temperatures:")]
    assert "neutral mu = 4 / (1 + 3 X_H) = 1.2195" in note and "no ElectronAbundance" in note
