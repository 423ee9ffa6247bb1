"""Synth star formation with the softened-Jeans criterion (sf_criterion="jeans"): lambda_J,s < kernel support."""

import h5py
import numpy as np
import pytest
import unyt

from snapcheck.cli import main
from snapcheck.criteria import jeans_length as criteria_jeans_length
from snapcheck.criteria import softened_jeans_length
from snapcheck.errors import InvalidParameterError
from snapcheck.sph.kernels import get_kernel
from snapcheck.synth import hydro, setups
from snapcheck.synth.integrator import (
    Integrator,
    Particles,
    RunParameters,
    isothermal_cs2,
    jeans_length,
)
from snapcheck.synth.integrator import softened_jeans_length as synth_softened_jeans_length
from snapcheck.units import G_INTERNAL

RHO_C = float(setups.nH_to_rho(1.0))   # the demo's stiffening density, n_H = 1 cm^-3


def _stiff_eos(T=100.0):
    return hydro.EquationOfState(isothermal_cs2(T), RHO_C, 2.0)


def test_jeans_length_is_the_criteria_one_at_the_eos_sound_speed_and_tends_to_a_constant_when_stiffened():
    """c t_ff,N with c^2 = dP/drho: the criteria module's Jeans lengths (gamma = 1) at the temperature whose
    isothermal sound speed is c; with P ~ rho^2 above rho_c the length tends to a constant."""
    nH = np.array([0.1, 1.0, 10.0, 100.0])
    rho = np.array([float(setups.nH_to_rho(n)) for n in nH])
    iso = hydro.EquationOfState(isothermal_cs2(100.0))
    ref = criteria_jeans_length(nH * unyt.cm**-3, 100 * unyt.K, gamma=1.0).to_value("pc")
    np.testing.assert_allclose(jeans_length(rho, iso), ref, rtol=1e-3)
    stiff = jeans_length(rho, _stiff_eos())
    # lambda^2 = cs2 (1 + 2 rho/rho_c) 3 pi / (32 G rho) -> 2 cs2 3 pi / (32 G rho_c) = (51.9 pc)^2
    assert stiff[-1] == pytest.approx(51.9, rel=0.01)
    assert np.all(np.diff(stiff) < 0) and stiff[0] > 2 * stiff[-1]
    # softened (eps = 200 pc, Wendland C2, exact free fall), the same as the criteria module at T (1 + 2 n/n_c)
    soft = synth_softened_jeans_length(rho, _stiff_eos(), 200.0)
    T_eff = 100.0 * (1 + 2 * rho / RHO_C) * unyt.K
    ref_s = softened_jeans_length(nH * unyt.cm**-3, T_eff, 200 * unyt.pc, gamma=1.0).to_value("pc")
    np.testing.assert_allclose(soft, ref_s, rtol=1e-3)
    assert np.all(soft > 1.8 * stiff) and soft[-1] > 3 * stiff[-1]
    assert soft[-1] == pytest.approx(160.0, rel=0.02)


def _ball(nH, n=1500, seed=4):
    rho = float(setups.nH_to_rho(nH))
    radius = (3 * n * 1e5 / (4 * np.pi * rho)) ** (1 / 3)
    pos = setups.uniform_sphere(n, radius, np.random.default_rng(seed))
    return Particles(pos, np.zeros_like(pos), 1e5, True)


@pytest.mark.parametrize("criterion", ["threshold", "jeans"])
def test_jeans_criterion_forms_stars_only_where_the_kernel_cannot_resolve_the_softened_jeans_length(criterion):
    """Stiffened gas at n_H = 50 cm^-3: resolved (H = 93 pc < lambda_J,s = 160 pc) it is stable under "jeans";
    clamped at h_min = 155 pc (H = 300 pc) it forms stars at the rate of eq. 14 under both criteria."""
    formed = {}
    for h_min in (0.0, 155.0):
        p = _ball(50.0)
        prm = RunParameters(softening=200.0, h_min=h_min, rho_c=RHO_C, gamma_b=2.0, star_formation=True,
                            sf_efficiency=1.0, sf_criterion=criterion, seed=3)
        run = Integrator(p, prm)           # solves the SPH densities
        inner = np.linalg.norm(p.positions, axis=1) < 0.5 * np.max(np.linalg.norm(p.positions, axis=1))
        H = get_kernel("wendland_c2").support(p.smoothing_lengths)
        lam = synth_softened_jeans_length(p.densities, prm.eos, 200.0)
        if h_min == 0:
            assert np.all(H[inner] < 0.75 * lam[inner])
        else:
            assert np.all(H > 1.8 * lam) and p.at_h_min.all()
        t_ff = np.sqrt(3 * np.pi / (32 * G_INTERNAL * p.densities))
        dt = 0.3 * float(np.median(t_ff))
        eligible = (H > lam) if criterion == "jeans" else np.ones(len(p), bool)
        expected = float(np.sum((1 - np.exp(-dt / t_ff))[eligible]))
        run._form_stars(dt)
        formed[h_min] = int((~p.is_gas).sum())
        assert abs(formed[h_min] - expected) < 4 * np.sqrt(expected) + 1
    if criterion == "jeans":
        assert formed[155.0] > 200 and formed[0.0] < 0.1 * formed[155.0]
    else:
        assert formed[0.0] > 150 and formed[155.0] > 150


def test_sf_criterion_is_checked_and_recorded(tmp_path):
    """An unknown criterion is refused; snapcheck synth --sf-criterion records it in the snapshot."""
    with pytest.raises(InvalidParameterError, match="sf_criterion"):
        RunParameters(softening=200.0, sf_criterion="virial")
    out = tmp_path / "c.hdf5"
    assert main(["synth", str(out), "-n", "200", "--t-end", "1Myr", "--star-formation", "--sf-criterion", "jeans",
                 "-q"]) == 0
    with h5py.File(out) as fh:
        assert fh["Parameters"].attrs["Synth:sf_criterion"] in ("jeans", b"jeans")
