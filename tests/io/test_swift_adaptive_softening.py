"""SWIFT's adaptive gas softening, read from a snapshot's own metadata (issue 24; SWIFT at 8a8f0d7).

Adaptive softening is a build option (``--with-adaptive-softening=yes``, configure.ac, which
defines ADAPTIVE_SOFTENING); ``Gravity:min/max_adaptive_softening`` are read in every build
(src/gravity_properties.c L248-L257), so SWIFT writes them into every snapshot, at their defaults
0 and FLT_MAX / 3 when unset, as the real fixtures show. Variants of a real fixture change only its
``Code`` group or ``Parameters`` to test the rule.
"""

import shutil

import h5py
import numpy as np
import pytest

import snapcheck

SNAP = "swift/coldbox_hmin_large_0004.hdf5"


def _variant(path, tmp_path, edit) -> str:
    target = tmp_path / "variant.hdf5"
    shutil.copyfile(path, target)
    with h5py.File(target, "r+") as fh:
        edit(fh)
    return str(target)


def _configure(options: str):
    def edit(fh):
        fh["Code"].attrs["Configuration options"] = np.bytes_(options)
    return edit


def test_default_limits_in_every_snapshot_do_not_make_the_softening_adaptive(fixture_file):
    path = fixture_file(SNAP)
    with h5py.File(path, "r") as fh:  # what SWIFT wrote without --with-adaptive-softening
        params = fh["Parameters"].attrs
        assert float(params["Gravity:max_adaptive_softening"]) > 1e38 and float(params["Gravity:min_adaptive_softening"]) == 0
    snap = snapcheck.open(path)
    res = snap.resolution
    assert res.softening_mode == "constant" and "no --with-adaptive-softening" in res.sources["softening_mode"]
    assert snap.softening_in_effect is None


def test_with_adaptive_softening_no_is_not_adaptive(fixture_file, tmp_path):
    # "adaptive-softening" appears in "--with-adaptive-softening=no" too: the value decides
    path = _variant(fixture_file(SNAP), tmp_path, _configure("'--with-kernel=wendland-C2 --with-adaptive-softening=no'"))
    assert snapcheck.open(path).resolution.softening_mode == "constant"


def test_adaptive_build_reports_the_per_particle_softening_in_effect(fixture_file, tmp_path):
    def edit(fh):
        _configure("'--with-kernel=wendland-C2 --with-adaptive-softening=yes'")(fh)
        fh["Parameters"].attrs["Gravity:min_adaptive_softening"] = np.bytes_("0.01")  # 10 pc (internal kpc)
    path = _variant(fixture_file(SNAP), tmp_path, edit)
    snap = snapcheck.open(path)
    res = snap.resolution
    assert res.softening_mode == "adaptive"
    assert "--with-adaptive-softening=yes" in res.sources["softening_mode"]
    assert "Gravity:min/max_adaptive_softening = 0.01/inf" in res.sources["softening_mode"]
    # the baryon softening stays what sets h_min (h_min_ratio x 3 eps / gamma_k): the same h_min as before
    assert float(res.h_min.to("pc")) == pytest.approx(77.45965501578388, rel=1e-9)
    assert "only an upper bound of the gas softening's floor" in res.sources["softening"]
    eff = snap.softening_in_effect
    stored = snap.gas.softenings.to_value("pc")
    assert eff["source"].startswith("PartType0/Softenings")
    assert (eff["min_pc"], eff["median_pc"], eff["max_pc"]) == pytest.approx(
        (stored.min(), np.median(stored), stored.max()), rel=1e-12)
    assert snap.metadata.derivations["adaptive_softening"]["min_pc"] == pytest.approx(10.0, rel=1e-3)


def test_without_a_build_record_limits_away_from_their_defaults_mean_adaptive_and_say_assumed(fixture_file, tmp_path):
    def edit(fh):
        del fh["Code"].attrs["Configuration options"]
        fh["Parameters"].attrs["Gravity:max_adaptive_softening"] = np.bytes_("0.5")
    path = _variant(fixture_file(SNAP), tmp_path, edit)
    res = snapcheck.open(path).resolution
    assert res.softening_mode == "adaptive" and res.sources["softening_mode"].startswith("assumed adaptive")
