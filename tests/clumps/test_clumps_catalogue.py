"""find_clumps: the star selection, the catalogue columns, the flags, the birth context, CSV."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest
import unyt

from snapcheck.clumps import (
    CATALOGUE_COLUMNS,
    find_clumps,
    select_formed_stars,
    shrinking_sphere_centre,
    write_catalogue_csv,
)
from snapcheck.errors import FieldNotFoundError, InvalidParameterError, UnitError


def _plummer(rng, n, a_pc, centre_pc):
    r = a_pc / np.sqrt(np.clip(rng.random(n), 1e-3, 0.95) ** (-2 / 3) - 1)
    v = rng.normal(size=(n, 3))
    return np.asarray(centre_pc) + v / np.linalg.norm(v, axis=1, keepdims=True) * r[:, None]


def _galaxy(seed=0):
    """A sparse disc of 3000 stars (born at 10-500 Myr) plus three clumps and a clump of IC stars."""
    rng = np.random.default_rng(seed)
    disc = np.c_[rng.uniform(-1.5e4, 1.5e4, (3000, 2)), rng.normal(0, 300, 3000)]
    inner = _plummer(rng, 300, 4.0, [1000.0, 0.0, 0.0])         # 1 kpc from the centre
    outer = _plummer(rng, 120, 4.0, [6000.0, 2000.0, 0.0])      # 6.3 kpc out
    heavy = _plummer(rng, 60, 3.0, [-8000.0, 0.0, 100.0])       # heavy particles: 60 x 2e6 Msun
    initial = _plummer(rng, 200, 4.0, [0.0, -7000.0, 0.0])      # present in the ICs
    x = np.vstack([disc, inner, outer, heavy, initial])
    m = np.r_[np.full(3000 + 300 + 120, 1e5), np.full(60, 2e6), np.full(200, 1e5)]
    t = np.r_[rng.uniform(10, 500, 3000 + 300 + 120 + 60), np.full(200, -1.0)]   # SWIFT: -1 = in the ICs
    return {"coordinates": unyt.unyt_array(x, "pc"), "masses": unyt.unyt_array(m, "Msun"),
            "particle_ids": np.arange(len(x)), "birth_times": unyt.unyt_array(t, "Myr")}


def test_catalogue_finds_the_clumps_formed_in_the_run_with_flags():
    stars = _galaxy()
    cat, labels = find_clumps(stars, centre=[0, 0, 0] * unyt.pc, return_labels=True)
    assert list(cat.columns) == list(CATALOGUE_COLUMNS)
    # most massive first: heavy (1.2e8), inner (3e7), outer (1.2e7); the IC clump is left out
    assert cat["members"].tolist() == [60, 300, 120]
    np.testing.assert_allclose(cat["mass_Msun"], [1.2e8, 3e7, 1.2e7])
    assert cat["massive"].tolist() == [True, False, False]
    assert cat["outside_centre"].tolist() == [True, False, True]
    np.testing.assert_allclose(cat["distance_pc"], [8000.6, 1000.0, 6324.6], rtol=2e-3)
    np.testing.assert_allclose(cat[["x_pc", "y_pc", "z_pc"]].to_numpy()[1], [1000, 0, 0], atol=2.0)
    assert np.all(labels[-200:] == -1)
    assert cat.attrs["linking_length_pc"] == 25.0 and cat.attrs["min_members"] == 50
    assert "birth_times > formed_after" in cat.attrs["selection"]
    # no birth information: NaN, not zero
    assert cat[["birth_nH_cm3", "birth_T_K", "jeans_mass_Msun"]].isna().all().all()


def test_include_initial_adds_the_clump_of_initial_stars():
    cat = find_clumps(_galaxy(), centre=[0, 0, 0] * unyt.pc, include_initial=True)
    assert sorted(cat["members"].tolist()) == [60, 120, 200, 300]


def test_half_mass_radius_and_extent_of_a_plummer_clump():
    """Plummer sphere: half the mass within a / sqrt(2^(2/3) - 1) = 1.305 a."""
    rng = np.random.default_rng(5)
    a = 3.0
    x = _plummer(rng, 20000, a, [0, 0, 0])
    stars = {"coordinates": unyt.unyt_array(x, "pc"), "masses": unyt.unyt_array(np.full(len(x), 10.0), "Msun")}
    cat = find_clumps(stars, include_initial=True, centre=[0, 0, 0] * unyt.pc)
    row = cat.iloc[0]
    com = x.mean(axis=0)                     # equal masses
    np.testing.assert_allclose(row[["x_pc", "y_pc", "z_pc"]].to_numpy(float), com, atol=1e-9)
    r = np.sqrt(((x - com) ** 2).sum(1))
    # clipping the mass fraction u at 0.95 moves the outer 5 % inwards but keeps the median
    expected = a / np.sqrt(0.5 ** (-2 / 3) - 1)
    assert row["half_mass_radius_pc"] == pytest.approx(expected, rel=0.03)
    assert row["members"] == len(x)          # a Plummer core this dense links completely at 25 pc
    assert row["max_extent_pc"] == pytest.approx(r.max(), rel=1e-9)
    M = 10.0 * len(x)
    assert row["mean_density_Msun_pc3"] == pytest.approx(0.5 * M / (4 / 3 * np.pi * expected**3), rel=0.1)
    # the densest member sits at the centre of the profile
    assert np.linalg.norm(row[["densest_x_pc", "densest_y_pc", "densest_z_pc"]].to_numpy(float)) < 0.3 * a


def test_clump_across_the_periodic_edge_has_its_centre_of_mass_at_the_edge():
    rng = np.random.default_rng(2)
    box = 4000.0
    x = np.mod(_plummer(rng, 400, 4.0, [0.0, 2000.0, 2000.0]), box)     # half at x ~ 0, half at x ~ 4000
    stars = {"coordinates": unyt.unyt_array(x, "pc"), "masses": unyt.unyt_array(np.full(400, 1e5), "Msun")}
    cat = find_clumps(stars, include_initial=True, boxsize=box * unyt.pc)
    assert cat["members"].tolist() == [400]
    cx = cat["x_pc"].iloc[0]
    assert min(cx, box - cx) < 2.0                     # at the edge, not at the box centre
    assert cat["max_extent_pc"].iloc[0] < 200.0
    # the default centre (shrinking sphere of all stars) is the clump itself
    assert cat["distance_pc"].iloc[0] < 2.0
    open_box = find_clumps(stars, include_initial=True)
    assert open_box["members"].sum() < 400 or len(open_box) > 1


def test_birth_conditions_give_the_softened_jeans_mass():
    from snapcheck.criteria import softened_jeans_mass

    stars = _galaxy()
    n = len(stars["masses"])
    rng = np.random.default_rng(1)
    nH = 10 ** rng.uniform(1, 3, n)
    T = rng.uniform(50, 500, n)
    stars["birth_densities"] = unyt.unyt_array(nH * 1.6735575e-24 / 0.74, "g/cm**3")
    stars["birth_temperatures"] = unyt.unyt_array(T, "K")
    _, labels = find_clumps(stars, centre=[0, 0, 0] * unyt.pc, return_labels=True)
    cat = find_clumps(stars, centre=[0, 0, 0] * unyt.pc, gas_context={"softening": 200 * unyt.pc, "method": "fit"})
    for g in range(len(cat)):
        members = labels == g
        assert cat["birth_nH_cm3"][g] == pytest.approx(np.median(nH[members]), rel=1e-3)
        assert cat["birth_T_K"][g] == pytest.approx(np.median(T[members]), rel=1e-12)
    expected = softened_jeans_mass(cat["birth_nH_cm3"].to_numpy() * unyt.cm**-3, cat["birth_T_K"].to_numpy() * unyt.K,
                                   200 * unyt.pc, kernel="wendland_c2", method="fit")
    np.testing.assert_allclose(cat["jeans_mass_Msun"], expected.to_value("Msun"), rtol=1e-12)
    assert np.all(cat["jeans_mass_Msun"] > 1e5)        # Fig. 1: softening makes it far above M_J,N
    without = find_clumps(stars, centre=[0, 0, 0] * unyt.pc)
    assert without["jeans_mass_Msun"].isna().all() and without["birth_nH_cm3"].notna().all()


def test_selection_rules_for_birth_times_and_scale_factors():
    base = {"coordinates": unyt.unyt_array(np.zeros((4, 3)), "pc")}
    times = dict(base, birth_times=unyt.unyt_array([-1.0, 0.0, 3.0, 0.2], "Gyr"))
    assert select_formed_stars(times)[0].tolist() == [False, False, True, True]
    assert select_formed_stars(times, formed_after=500 * unyt.Myr)[0].tolist() == [False, False, True, False]
    factors = dict(base, birth_scale_factors=np.array([-1.0, 0.05, 0.3, 0.5]))
    assert select_formed_stars(factors)[0].tolist() == [False, True, True, True]
    assert select_formed_stars(factors, formed_after=0.1)[0].tolist() == [False, False, True, True]
    with pytest.raises(UnitError, match="needs a unit of time"):
        select_formed_stars(times, formed_after=0.1)
    with pytest.raises(UnitError, match="scale factor"):
        select_formed_stars(factors, formed_after=1 * unyt.Gyr)
    with pytest.raises(FieldNotFoundError, match="include_initial=True"):
        select_formed_stars(base)
    assert select_formed_stars(base, include_initial=True)[0].all()


def test_no_stars_formed_gives_an_empty_catalogue_with_the_columns():
    stars = _galaxy()
    cat = find_clumps(stars, formed_after=1 * unyt.Gyr, centre=[0, 0, 0] * unyt.pc)
    assert len(cat) == 0 and list(cat.columns) == list(CATALOGUE_COLUMNS)
    assert cat["outside_centre"].dtype == bool


def test_csv_export_round_trips():
    cat = find_clumps(_galaxy(), centre=[0, 0, 0] * unyt.pc)
    text = write_catalogue_csv(cat, "-")
    back = pd.read_csv(io.StringIO(text))
    assert list(back.columns) == list(cat.columns)
    np.testing.assert_allclose(back["mass_Msun"], cat["mass_Msun"], rtol=1e-15)
    assert back["massive"].tolist() == cat["massive"].tolist()


def test_csv_export_to_a_file(tmp_path):
    cat = find_clumps(_galaxy(), centre=[0, 0, 0] * unyt.pc)
    path = write_catalogue_csv(cat, tmp_path / "clumps.csv")
    assert pd.read_csv(path)["members"].tolist() == cat["members"].tolist()


def test_shrinking_sphere_finds_a_galaxy_straddling_the_box_edge():
    rng = np.random.default_rng(0)
    box = 50.0
    x = np.mod(np.vstack([rng.normal(0, 1.0, (4000, 3)) + [0.0, 25.0, 49.5], rng.uniform(0, box, (4000, 3))]), box)
    c = shrinking_sphere_centre(unyt.unyt_array(x, "kpc"), boxsize=box * unyt.kpc).to_value("kpc")
    d = (c - [0.0, 25.0, 49.5] + box / 2) % box - box / 2
    assert np.all(np.abs(d) < 0.3)


@pytest.mark.parametrize("stars, kwargs, error, match", [
    ({"masses": unyt.unyt_array([1.0], "Msun")}, {}, FieldNotFoundError, "coordinates"),
    ({"coordinates": np.zeros((1, 3)), "masses": unyt.unyt_array([1.0], "Msun")}, {}, UnitError, "unyt"),
    ({"coordinates": unyt.unyt_array(np.zeros((2, 3)), "pc"), "masses": unyt.unyt_array([1.0], "Msun")},
     {"include_initial": True}, InvalidParameterError, "shape"),
    ({"coordinates": unyt.unyt_array(np.zeros((1, 3)), "pc"), "masses": unyt.unyt_array([1.0], "Msun")},
     {"include_initial": True, "linking_length": 25.0}, UnitError, "linking_length"),
    ({"coordinates": unyt.unyt_array(np.zeros((1, 3)), "pc"), "masses": unyt.unyt_array([1.0], "Msun")},
     {"include_initial": True, "min_members": 0}, InvalidParameterError, "min_members"),
])
def test_find_clumps_bad_input(stars, kwargs, error, match):
    with pytest.raises(error, match=match):
        find_clumps(stars, **kwargs)
