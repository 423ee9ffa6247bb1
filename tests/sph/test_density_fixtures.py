"""The density solve against real SWIFT and Gadget-4 output (fixtures/, read with h5py).

Reference values: fixtures/swift/README.md and fixtures/gadget4/README.md.
Particles are matched by ParticleIDs (SWIFT reorders them in every snapshot).
"""

import h5py
import numpy as np
import pytest
import unyt

from snapcheck.sph import density, get_kernel, kernel_density

SWIFT_CGS = "Conversion factor to CGS (not including cosmological corrections)"
H_MIN_LARGE = 0.0774597 * unyt.kpc  # h_min_ratio 0.25 x 3 x 0.2 kpc / 1.936492 (README)


def _swift(path):
    with h5py.File(path, "r") as f:
        g = f["PartType0"]

        def read(key, unit):
            return (g[key][:].astype(np.float64) * g[key].attrs[SWIFT_CGS][0] * unyt.Unit(unit))

        return {
            "pos": read("Coordinates", "cm").to("pc"),
            "m": read("Masses", "g").to("Msun"),
            "rho": read("Densities", "g/cm**3").to("Msun/pc**3"),
            "h": read("SmoothingLengths", "cm").to("pc"),
            "ids": g["ParticleIDs"][:],
            "box": (f["Header"].attrs["BoxSize"] * g["Coordinates"].attrs[SWIFT_CGS][0] * unyt.cm).to("pc"),
        }


GADGET_SNAPSHOTS = {"runA_adiabatic_dmfof": "gadget4/runA_adiabatic_dmfof/snapshot_009.hdf5",
                    "runC_isothermal_gasfof": "gadget4/runC_isothermal_gasfof/snapshot_008.hdf5"}


def _gadget(path):
    with h5py.File(path, "r") as f:
        g = f["PartType0"]

        def read(key, unit):
            return g[key][:] * g[key].attrs["to_cgs"] * unyt.Unit(unit)

        return {
            "pos": read("Coordinates", "cm").to("pc"),
            "m": read("Masses", "g").to("Msun"),
            "rho": read("Density", "g/cm**3").to("Msun/pc**3"),
            "H": read("SmoothingLength", "cm").to("pc"),
            "box": (f["Header"].attrs["BoxSize"] * g["Coordinates"].attrs["to_cgs"] * unyt.cm).to("pc"),
            "ngb": int(f["Parameters"].attrs["DesNumNgb"]),
        }


def _order(ids, reference_ids):
    """Index into the reference file for every particle of the first."""
    ia, ib = np.argsort(ids), np.argsort(reference_ids)
    assert np.array_equal(ids[ia], reference_ids[ib])
    out = np.empty(len(ids), np.int64)
    out[ia] = ib
    return out


def _rel(a, b):
    return np.abs(np.asarray(a) / np.asarray(b) - 1.0)


@pytest.fixture(scope="module")
def swift_large(fixture_file):
    return _swift(fixture_file("swift/coldbox_hmin_large_0004.hdf5"))


@pytest.fixture(scope="module")
def recomputed_without_hmin(swift_large):
    s = swift_large
    return density(s["pos"], s["m"], boxsize=s["box"], h_guess=s["h"], h_min=0)


def test_swift_hmin_zero_matches_swift_own_restart_with_tiny_hmin(swift_large, recomputed_without_hmin, fixture_file):
    ref = _swift(fixture_file("swift/recompute_hmin_small_0000.hdf5"))
    idx = _order(swift_large["ids"], ref["ids"])
    d = recomputed_without_hmin
    assert d.converged.all() and not d.at_h_min.any()
    rel = _rel(d.densities.to("Msun/pc**3"), ref["rho"][idx])
    assert np.median(rel) < 1e-3 and np.percentile(rel, 99) < 1e-2   # issue 4; measured 1.5e-6, 1.1e-4
    rel_h = _rel(d.smoothing_lengths.to("pc"), ref["h"][idx])
    assert np.median(rel_h) < 1e-3 and np.percentile(rel_h, 99) < 1e-2


def test_swift_recomputed_over_stored_density_reproduces_readme_numbers(swift_large, recomputed_without_hmin):
    ratio = np.asarray(recomputed_without_hmin.densities / swift_large["rho"])
    # README: median 1.416, p90 6.84, p99 28.9, max 173.7, min 0.22
    assert np.median(ratio) == pytest.approx(1.416, abs=0.002)
    assert np.percentile(ratio, 90) == pytest.approx(6.84, abs=0.02)
    assert np.percentile(ratio, 99) == pytest.approx(28.9, abs=0.1)
    assert ratio.max() == pytest.approx(173.7, abs=0.5)
    assert ratio.min() == pytest.approx(0.22, abs=0.01)
    at_hmin = swift_large["h"].to_value("pc") <= H_MIN_LARGE.to_value("pc") * (1 + 1e-4)  # h tolerance
    assert at_hmin.sum() == 22871
    assert np.median(ratio[at_hmin]) == pytest.approx(2.10, abs=0.01)
    assert recomputed_without_hmin.smoothing_lengths.min().to_value("pc") == pytest.approx(2.87, abs=0.01)
    nH = recomputed_without_hmin.nH.to_value("cm**-3")
    assert np.max(nH) * 0.752 / 0.74 == pytest.approx(241_500, rel=2e-3)  # README uses X_H = 0.752


def test_swift_snapshot_hmin_matches_swift_own_restart_with_same_hmin(swift_large, fixture_file):
    s = swift_large
    ref = _swift(fixture_file("swift/recompute_hmin_large_0000.hdf5"))
    idx = _order(s["ids"], ref["ids"])
    d = density(s["pos"], s["m"], boxsize=s["box"], h_guess=s["h"], h_min=H_MIN_LARGE)
    rel = _rel(d.densities.to("Msun/pc**3"), ref["rho"][idx])
    assert np.median(rel) < 1e-3 and np.percentile(rel, 99) < 1e-2   # measured 6e-7, 5e-5
    at_ref = ref["h"].to_value("pc")[idx] <= H_MIN_LARGE.to_value("pc") * (1 + 1e-4)
    assert np.mean(d.at_h_min == at_ref) > 0.999
    np.testing.assert_allclose(d.smoothing_lengths[d.at_h_min].to_value("pc"), H_MIN_LARGE.to_value("pc"), rtol=1e-12)


def test_kernel_sum_at_stored_h_reproduces_swift_fresh_densities(fixture_file):
    ref = _swift(fixture_file("swift/recompute_hmin_small_0000.hdf5"))
    rho = kernel_density(ref["pos"], ref["m"], ref["h"], boxsize=ref["box"])
    rel = _rel(rho, ref["rho"])
    assert np.median(rel) < 1e-6 and rel.max() < 1e-5   # README: better than 1e-5 (float32 storage)


def test_kernel_sum_at_stored_h_shows_swift_drifted_densities(swift_large, fixture_file):
    """Mid-run snapshot: stored densities are drifted predictions; a fresh sum differs by per cents.

    README: SWIFT's own fresh recomputation over the stored density is 0.87-1.23.
    """
    s = swift_large
    ref = _swift(fixture_file("swift/recompute_hmin_large_0000.hdf5"))
    idx = _order(s["ids"], ref["ids"])
    fresh_over_stored = np.asarray(ref["rho"][idx] / s["rho"])
    assert fresh_over_stored.min() == pytest.approx(0.87, abs=0.01)
    assert fresh_over_stored.max() == pytest.approx(1.23, abs=0.01)
    rel = _rel(kernel_density(s["pos"], s["m"], s["h"], boxsize=s["box"]), s["rho"])
    assert np.median(rel) < 1e-2 and np.percentile(rel, 99) > 2e-2


@pytest.mark.parametrize("run", ["runA_adiabatic_dmfof", "runC_isothermal_gasfof"])
def test_gadget4_definition_reproduces_stored_density_and_support(run, fixture_file):
    g = _gadget(fixture_file(GADGET_SNAPSHOTS[run]))
    cubic = get_kernel("cubic_spline")
    d = density(g["pos"], g["m"], boxsize=g["box"], kernel="cubic_spline", definition="gadget", n_ngb=g["ngb"])
    assert d.converged.all()
    np.testing.assert_allclose(d.neighbour_counts, 64.0, atol=0.01)
    rel = _rel(d.densities, g["rho"])
    assert np.median(rel) < 3e-3 and np.percentile(rel, 99) < 1e-2   # measured <= 3e-5, 5.5e-4
    rel_h = _rel(d.kernel_support, g["H"])
    assert np.median(rel_h) < 3e-3 and np.percentile(rel_h, 99) < 1e-2
    np.testing.assert_allclose(d.smoothing_lengths.to_value("pc") * cubic.gamma_k, d.kernel_support.to_value("pc"))


@pytest.mark.parametrize("run", ["runA_adiabatic_dmfof", "runC_isothermal_gasfof"])
def test_kernel_sum_at_stored_support_reproduces_gadget4_density_to_round_off(run, fixture_file):
    g = _gadget(fixture_file(GADGET_SNAPSHOTS[run]))
    cubic = get_kernel("cubic_spline")
    rho = kernel_density(g["pos"], g["m"], g["H"] / cubic.gamma_k, kernel="cubic_spline", boxsize=g["box"])
    assert _rel(rho, g["rho"]).max() < 1e-12   # README: ~1e-14


def test_gadget4_unweighted_definition_differs_for_unequal_masses(fixture_file):
    """runA's masses scatter +-20 %: the SWIFT (unweighted) number gives other supports."""
    g = _gadget(fixture_file(GADGET_SNAPSHOTS["runA_adiabatic_dmfof"]))
    swift = density(g["pos"], g["m"], boxsize=g["box"], kernel="cubic_spline", definition="swift", n_ngb=64)
    rel = _rel(swift.kernel_support, g["H"])
    assert np.percentile(rel, 99) > 2e-2
