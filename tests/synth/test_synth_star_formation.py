"""Synth star formation (eq. 14), birth times as SWIFT and Gadget-4 write them, several outputs per run."""

import h5py
import numpy as np
import pytest
import unyt

import snapcheck
from snapcheck.cli import main
from snapcheck.clumps import select_formed_stars
from snapcheck.io.write import write_gadget4, write_swift
from snapcheck.synth import setups
from snapcheck.synth.integrator import Integrator, Particles, RunParameters
from snapcheck.synth.run import output_paths, output_times, synthesise, write_outputs


def _dense_ball(n=2000, nH=100.0, seed=3):
    """Gas at rest in a uniform ball of n_H = ``nH`` (cm^-3), 1e5 Msun particles."""
    rho = float(setups.nH_to_rho(nH))
    radius = (3 * n * 1e5 / (4 * np.pi * rho)) ** (1 / 3)
    pos = setups.uniform_sphere(n, radius, np.random.default_rng(seed))
    return Particles(pos, np.zeros_like(pos), 1e5, True)


def test_star_formation_probability_is_eq14_and_respects_the_thresholds():
    """P = 1 - exp(-e_sf dt / t_ff,N) above the density threshold, none below or when too warm."""
    p = _dense_ball()
    prm = RunParameters(softening=200.0, star_formation=True, sf_efficiency=0.5, sf_nH_threshold=0.1, seed=7)
    run = Integrator(p, prm)
    n = len(p)
    # put every particle at n_H = 100 except the first 500, which sit below the threshold
    rho = float(setups.nH_to_rho(100.0))
    p.densities[:] = rho
    p.densities[:500] = float(setups.nH_to_rho(0.05))
    t_ff = float(setups.newtonian_free_fall_time(rho))          # 4.4 Myr at n_H = 100 (eq. A10)
    assert t_ff == pytest.approx(4.4, rel=0.02)
    dt = 0.4 * t_ff
    run._form_stars(dt)
    prob = 1 - np.exp(-0.5 * dt / t_ff)                           # 0.181
    formed = ~p.is_gas
    expected = (n - 500) * prob
    assert abs(formed.sum() - expected) < 4 * np.sqrt(expected * (1 - prob))
    assert not formed[:500].any()
    assert np.all(np.isnan(p.densities[formed])) and np.all(p.birth_times[formed] == p.time)
    # warmer than sf_T_max: nothing forms
    q = _dense_ball()
    warm = Integrator(q, RunParameters(softening=200.0, star_formation=True, sf_efficiency=1.0, temperature=2000.0,
                                       sf_T_max=1000.0))
    q.densities[:] = rho
    warm._form_stars(dt)
    assert q.is_gas.all()


def test_new_stars_keep_the_gas_velocity_mass_and_id():
    """Star formation after the kick changes nothing but the type: compare with the same step without it."""
    a, b = _dense_ball(400, nH=50.0), _dense_ball(400, nH=50.0)
    rng = np.random.default_rng(1)
    v = rng.normal(0.0, 3.0, (400, 3))
    a.velocities[:], b.velocities[:] = v, v
    run_sf = Integrator(a, RunParameters(softening=200.0, star_formation=True, sf_efficiency=1.0, seed=2))
    run_no = Integrator(b, RunParameters(softening=200.0, star_formation=False))
    run_sf.step(1.0)
    run_no.step(1.0)
    stars = ~a.is_gas
    assert 5 < stars.sum() < 200
    np.testing.assert_array_equal(a.velocities[stars], b.velocities[stars])
    np.testing.assert_array_equal(a.positions[stars], b.positions[stars])
    np.testing.assert_array_equal(a.masses[stars], b.masses[stars])
    np.testing.assert_array_equal(a.particle_ids[stars], b.particle_ids[stars])


@pytest.fixture(scope="module")
def small_run():
    """A 400-particle cloud, 6 Myr, three outputs, fast star formation (e_sf = 0.5)."""
    return synthesise("clumpy_cloud", n_particles=400, t_end=6 * unyt.Myr, star_formation=True, sf_efficiency=0.5,
                      outputs=3, cloud={"particles_per_clump": 100}, seed=4)


@pytest.mark.parametrize("fmt, dataset, ic_value", [("swift", "BirthTimes", -1.0), ("gadget", "StellarFormationTime", 0.0)])
def test_birth_times_are_written_as_the_codes_write_them_and_select_the_new_stars(tmp_path, small_run, fmt,
                                                                                  dataset, ic_value):
    run = small_run.output_runs()[-1]
    p = run.particles
    # one star of the initial conditions (no birth time) besides the ones formed in the run
    p = p.copy()
    p.is_gas[0], p.birth_times[0] = False, np.nan
    run.particles = p
    n_new = int(np.isfinite(p.birth_times[~p.is_gas]).sum())
    assert n_new > 20
    path = tmp_path / f"snap_{fmt}.hdf5"
    from snapcheck.synth.run import write_snapshot

    write_snapshot(path, run, format=fmt)
    with h5py.File(path, "r") as fh:
        raw = fh[f"PartType4/{dataset}"][:]
        assert raw.shape == (n_new + 1,)
        assert np.count_nonzero(np.isclose(raw, ic_value, rtol=1e-12, atol=1e-12)) == 1
    snap = snapcheck.open(path)
    ic_value = -977.792 if fmt == "swift" else 0.0     # -1 in SWIFT's internal time unit kpc / (km/s), in Myr
    birth = snap.stars.birth_times.to_value("Myr")
    ids = snap.stars.particle_ids
    order = np.argsort(p.particle_ids[~p.is_gas])
    expected = np.where(np.isfinite(p.birth_times[~p.is_gas]), p.birth_times[~p.is_gas], ic_value)[order]
    np.testing.assert_allclose(birth[np.argsort(ids)], expected, rtol=1e-6, atol=1e-9)
    formed, rule = select_formed_stars(snap.stars)
    assert formed.sum() == n_new and "birth_times" in rule
    assert not formed[np.flatnonzero(ids == p.particle_ids[0])].any()
    # the stars move with the velocities of the gas they came from
    v = snap.stars.velocities.to_value("pc/Myr")
    np.testing.assert_allclose(v[np.argsort(ids)], p.velocities[~p.is_gas][order], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("writer, dataset", [(write_swift, "BirthScaleFactors"), (write_gadget4, "StellarFormationTime")])
def test_birth_scale_factors_of_a_cosmological_run_select_the_new_stars(tmp_path, writer, dataset):
    """Cosmological SWIFT writes BirthScaleFactors, Gadget-4 a scale factor in StellarFormationTime."""
    rng = np.random.default_rng(2)
    a_birth = np.array([0.0, 0.2, 0.45, 0.49] + [0.3] * 6)   # 0: a star of the ICs (Gadget-4's convention)
    gas = {"coordinates": unyt.unyt_array(rng.random((50, 3)), "Mpc"), "masses": unyt.unyt_array(np.full(50, 1e6), "Msun"),
           "smoothing_lengths": unyt.unyt_array(np.full(50, 50.0), "kpc")}
    stars = {"coordinates": unyt.unyt_array(rng.random((10, 3)), "Mpc"),
             "masses": unyt.unyt_array(np.full(10, 1e6), "Msun"), "birth_scale_factors": a_birth}
    path = tmp_path / "cosmo.hdf5"
    writer(path, boxsize=1 * unyt.Mpc, gas=gas, stars=stars, softening=1 * unyt.kpc, scale_factor=0.5, little_h=0.7)
    with h5py.File(path, "r") as fh:
        np.testing.assert_allclose(fh[f"PartType4/{dataset}"][:], a_birth)
    snap = snapcheck.open(path)
    np.testing.assert_allclose(snap.stars.birth_scale_factors, a_birth)
    formed, _rule = select_formed_stars(snap.stars)
    assert formed.tolist() == [False] + [True] * 9
    # the reader turns the scale factors into cosmic times with the file's cosmology: monotonic in a
    t = snap.stars.birth_times.to_value("Myr")
    assert not t[0] > 0 and t[1] < t[4] < t[2] < t[3] < float(snap.time.to_value("Myr"))
    late, _ = select_formed_stars(snap.stars, formed_after=0.5 * (t[4] + t[2]) * unyt.Myr)
    assert late.tolist() == [False, False, True, True] + [False] * 6
    # the scale factors alone (as a dict, without a cosmology) select the same stars
    late_a, rule_a = select_formed_stars({"coordinates": stars["coordinates"], "birth_scale_factors": a_birth},
                                         formed_after=0.4)
    assert late_a.tolist() == late.tolist() and "scale" in rule_a


@pytest.mark.slow
def test_several_outputs_are_numbered_like_swift_and_audit_as_one_run(tmp_path, small_run):
    assert output_times(6.0, 3) == [0.0, 3.0, 6.0]
    assert output_times(6.0, 1) == [6.0]
    runs = small_run.output_runs()
    assert [round(r.particles.time, 9) for r in runs] == [0.0, 3.0, 6.0]
    # stars only accumulate and the end state is the run's
    n_stars = [int((~r.particles.is_gas).sum()) for r in runs]
    assert n_stars[0] == 0 and n_stars[0] <= n_stars[1] <= n_stars[2] == int((~small_run.particles.is_gas).sum())
    paths = write_outputs(tmp_path / "cloud.hdf5", small_run)
    assert [p.rsplit("/", 1)[-1] for p in paths] == ["cloud_0000.hdf5", "cloud_0001.hdf5", "cloud_0002.hdf5"]
    assert output_paths("x.hdf5", 2, "gadget") == ["x_000.hdf5", "x_001.hdf5"]
    snaps = [snapcheck.open(p) for p in paths]
    assert [round(float(s.time.to_value("Myr")), 6) for s in snaps] == [0.0, 3.0, 6.0]
    result = snapcheck.audit(snaps, quick=True)
    assert result.same_run
    from snapcheck.report.figures import group_runs, run_series

    runs_found = group_runs(result.snapshots)
    assert runs_found == [[0, 1, 2]]
    series = run_series(result.snapshots, runs_found)
    assert len(series) == 1 and series[0]["times_Myr"] == pytest.approx([0.0, 3.0, 6.0])
    # the formed stellar mass of the series is the stars of each output
    assert series[0]["formed_mass_Msun"] == pytest.approx([1e5 * n for n in n_stars], rel=1e-9)


def test_synth_cli_writes_numbered_outputs_and_a_scan(tmp_path, capsys):
    out = tmp_path / "c.hdf5"
    assert main(["synth", str(out), "-n", "400", "--t-end", "2Myr", "--outputs", "2", "--star-formation",
                 "--sf-efficiency", "0.3", "--format", "gadget", "-q"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c_000.hdf5", "c_001.hdf5"]
    with h5py.File(tmp_path / "c_001.hdf5", "r") as fh:
        assert float(fh["Parameters"].attrs["Synth:sf_efficiency"]) == pytest.approx(0.3)
    scan = tmp_path / "scan" / "s.hdf5"
    scan.parent.mkdir()
    assert main(["synth", str(scan), "--setup", "fig2_clumped", "--scan", "h_min_ratio=0.5,0.1", "-q"]) == 0
    names = sorted(p.name for p in scan.parent.iterdir())
    assert names == ["s_hmin0.1.hdf5", "s_hmin0.5.hdf5"]
    h = {n: float(snapcheck.open(scan.parent / n).resolution.h_min.to_value("pc")) for n in names}
    assert h["s_hmin0.5.hdf5"] == pytest.approx(5 * h["s_hmin0.1.hdf5"])
    assert main(["synth", str(scan), "--scan", "h_min_ratio=0.5"]) == 2
    assert "at least two" in capsys.readouterr().err
