"""Writers for SWIFT-like and Gadget-family snapshot files, with the metadata the readers read.

Used by :mod:`snapcheck.synth` and by tests. Every column is given as a unyt array in
**physical** units (any unit of the right dimension); the writer converts it to the file's code
units and comoving convention. ``smoothing_lengths`` is always SWIFT's h (support / gamma_k):
Gadget-family writers store the support ``gamma_k h`` in ``SmoothingLength`` (or accept a
``kernel_support`` column directly). A written file reads back with :func:`snapcheck.open` to the
same values (to floating-point rounding of the unit factors), in the same particle order, unless
``cells`` asks for a SWIFT cell table, which sorts particles by cell.

Particle dicts map snapcheck column names (``coordinates``, ``velocities``, ``masses``,
``particle_ids``, ``densities``, ``smoothing_lengths``, ``internal_energies``, ``temperatures``,
``birth_times``, ``birth_scale_factors``, ``initial_masses``, ``hydrogen_mass_fractions``,
``electron_abundances``, ...) to arrays. Unknown names are written too (CamelCase dataset name).

Examples
--------
>>> import numpy as np, unyt, tempfile, os, snapcheck
>>> from snapcheck.io.write import write_swift
>>> rng = np.random.default_rng(1)
>>> gas = {"coordinates": unyt.unyt_array(rng.random((100, 3)), "kpc"),
...        "masses": unyt.unyt_array(np.full(100, 1e5), "Msun"),
...        "smoothing_lengths": unyt.unyt_array(np.full(100, 0.1), "kpc")}
>>> path = os.path.join(tempfile.mkdtemp(), "snap_0000.hdf5")
>>> write_swift(path, boxsize=1 * unyt.kpc, time=10 * unyt.Myr, gas=gas, softening=200 * unyt.pc,
...             h_min_ratio=0.25)
>>> snap = snapcheck.open(path)
>>> print(snap.code, len(snap.gas), f"{float(snap.resolution.h_min):.2f}")
SWIFT 100 77.46
"""

from __future__ import annotations

import dataclasses
import math
import os

import h5py
import numpy as np

from .._lazy import lazy_module
from ..errors import InvalidParameterError
from ..sph.kernels import get_kernel
from ..units import DEFAULT_ETA
from .mu import SWIFT_DEFAULT_X_H

unyt = lazy_module("unyt")  # imported on first use: the readers and `snapcheck info` need no unyt

__all__ = ["is_snapcheck_snapshot", "write_swift", "write_gadget4", "write_gadget2", "write_eagle", "write_gizmo", "write_arepo",
           "SWIFT_UNITS", "GADGET_UNITS"]

SWIFT_UNITS = {"length": 3.08567758149e21, "mass": 1.98841e43, "velocity": 1e5}
"""The fixture units of SWIFT runs (cm, g, cm/s): kpc, 1e10 Msun, km/s."""
GADGET_UNITS = {"length": 3.085678e21, "mass": 1.989e43, "velocity": 1e5}
"""Gadget's usual code units (cm, g, cm/s): kpc (/h), 1e10 Msun (/h), km/s."""

_SWIFT_NAMES = {"coordinates": "Coordinates", "velocities": "Velocities", "masses": "Masses",
                "particle_ids": "ParticleIDs", "densities": "Densities", "smoothing_lengths": "SmoothingLengths",
                "internal_energies": "InternalEnergies", "temperatures": "Temperatures",
                "birth_times": "BirthTimes", "birth_scale_factors": "BirthScaleFactors",
                "initial_masses": "InitialMasses", "element_mass_fractions": "ElementMassFractions",
                "pressures": "Pressures", "entropies": "Entropies", "potentials": "Potentials",
                "softenings": "Softenings"}
# SWIFT's a-scale exponents (comoving -> physical) per column; others 0
_SWIFT_A_EXPONENT = {"coordinates": 1.0, "smoothing_lengths": 1.0, "densities": -3.0, "internal_energies": -2.0,
                     "pressures": -5.0, "softenings": 1.0, "entropies": 0.0, "potentials": -1.0}
_SWIFT_KERNEL_NAMES = {"wendland_c2": "Wendland C2", "cubic_spline": "Cubic spline", "quintic_spline": "Quintic spline",
                       "wendland_c4": "Wendland C4", "wendland_c6": "Wendland C6"}
_SWIFT_TYPES = {"gas": 0, "dark_matter": 1, "stars": 4, "black_holes": 5}
_GADGET_TYPES = {"gas": 0, "dark_matter": 1, "stars": 4, "black_holes": 5}
_GADGET_COSMO = {  # name: (a exponent, h exponent) in the Gadget-2 convention
    "coordinates": (1.0, -1.0), "velocities": (0.5, 0.0), "masses": (0.0, -1.0), "initial_masses": (0.0, -1.0),
    "densities": (-3.0, 2.0), "kernel_support": (1.0, -1.0), "internal_energies": (0.0, 0.0),
    "pressures": (-3.0, 2.0), "potentials": (-1.0, 0.0), "birth_times": (0.0, -1.0),
}
_GADGET_KERNEL_FLAGS = {"cubic_spline": "CUBIC_SPLINE_KERNEL", "wendland_c2": "WENDLAND_C2_KERNEL",
                        "wendland_c4": "WENDLAND_C4_KERNEL", "wendland_c6": "WENDLAND_C6_KERNEL",
                        "quintic_spline": "QUINTIC_KERNEL"}


# ---------------------------------------------------------------------------------------------
# shared helpers
def _dims(q) -> tuple[float, float, float, float]:
    """(length, mass, time, temperature) exponents of a unyt array's dimension."""
    if not isinstance(q, unyt.unyt_array):
        return 0.0, 0.0, 0.0, 0.0
    powers = {str(k): float(v) for k, v in q.units.dimensions.as_powers_dict().items()}
    return (powers.get("(length)", 0.0), powers.get("(mass)", 0.0), powers.get("(time)", 0.0),
            powers.get("(temperature)", 0.0))


def _cgs(q) -> np.ndarray:
    """Values of ``q`` in CGS (float64); plain arrays are taken as dimensionless numbers."""
    if isinstance(q, unyt.unyt_array):
        return np.asarray(q.in_cgs().d, dtype=np.float64)
    return np.asarray(q)


def _scalar(q, unit: str, name: str) -> float:
    if not isinstance(q, unyt.unyt_array):
        if q == 0:
            return 0.0
        raise InvalidParameterError(name, q, f"needs a unit (for example {unit})")
    return float(q.to(unit).v)


def _camel(name: str) -> str:
    return "".join(part.capitalize() for part in name.split("_"))


def _check_columns(kind: str, data: dict) -> int:
    if "coordinates" not in data:
        raise InvalidParameterError(kind, sorted(data), "needs a 'coordinates' column")
    n = len(data["coordinates"])
    for key, value in data.items():
        if len(value) != n:
            raise InvalidParameterError(f"{kind}[{key!r}]", len(value), f"has a length different from coordinates ({n})")
    return n


def _default_cosmology(little_h):
    from astropy.cosmology import LambdaCDM

    return LambdaCDM(H0=100.0 * (little_h or 0.7), Om0=0.3, Ode0=0.7, Ob0=0.048)


def _split(n: int, nfiles: int) -> list[tuple[int, int]]:
    edges = np.linspace(0, n, nfiles + 1).round().astype(int)
    return [(int(edges[i]), int(edges[i + 1])) for i in range(nfiles)]


def _member_paths(path: str, nfiles: int) -> list[str]:
    if nfiles == 1:
        return [path]
    stem = path[:-5] if path.endswith(".hdf5") else path
    return [f"{stem}.{i}.hdf5" for i in range(nfiles)]


def _set_attrs(obj, attrs: dict) -> None:
    for key, value in attrs.items():
        if isinstance(value, bool):
            obj.attrs[key] = np.int32(value)
        elif isinstance(value, (int, float, np.number, np.ndarray)):
            obj.attrs[key] = value
        else:  # str, None and anything else: stored as text, as SWIFT stores every parameter
            obj.attrs[key] = np.bytes_(str(value))


# ---------------------------------------------------------------------------------------------
# SWIFT
def _cell_order(coords: np.ndarray, box: np.ndarray, cells: int):
    """Cell index of each particle on a cells^3 top-level grid, and the sort order."""
    idx = np.floor(np.mod(coords, box) / box * cells).astype(np.int64)
    idx = np.clip(idx, 0, cells - 1)
    flat = (idx[:, 0] * cells + idx[:, 1]) * cells + idx[:, 2]
    return flat, np.argsort(flat, kind="stable")


def write_swift(path, *, boxsize, time=None, gas: dict, stars: dict | None = None, dark_matter: dict | None = None,
                black_holes: dict | None = None, softening=None, comoving_softening=None, h_min_ratio=None,
                eta: float = DEFAULT_ETA, kernel: str = "wendland_c2", scale_factor: float = 1.0, little_h=None,
                cosmology=None, units: dict | None = None, hydrogen_mass_fraction: float = SWIFT_DEFAULT_X_H,
                equation_of_state: str = "Ideal gas", isothermal_internal_energy=None, adiabatic_index: float = 5 / 3,
                periodic: bool = True, adaptive_softening: bool = False, parameters: dict | None = None,
                cells: int = 0, nfiles: int = 1, virtual: bool = True) -> None:
    """Write a SWIFT-like snapshot with the layout :mod:`snapcheck.io.swift` reads.

    Parameters
    ----------
    path : str or os.PathLike
        Output file. With ``nfiles > 1`` the members are ``stem.0.hdf5 ... stem.N-1.hdf5`` and, if
        ``virtual``, ``path`` itself becomes SWIFT's virtual meta-file.
    boxsize : unyt_quantity or unyt_array (3,), length
        Physical box size.
    time : unyt_quantity, time, optional
        Simulation time (cosmic time in a cosmological run; default: the cosmology's age at
        ``scale_factor``, or 0).
    gas, stars, dark_matter, black_holes : dict of str to unyt_array
        Columns in physical units (see the module docstring). ``smoothing_lengths`` is h.
    softening : unyt_quantity, length
        Plummer-equivalent physical baryon softening (written as the maximal physical softening).
    comoving_softening : unyt_quantity, length, optional
        Comoving baryon softening (default ``softening / a``).
    h_min_ratio : float, optional
        SWIFT's ``SPH:h_min_ratio``.
    eta : float
        ``SPH:resolution_eta``.
    kernel : str
        SPH kernel name.
    scale_factor : float
        a; a run is cosmological if ``a != 1`` or ``little_h`` or ``cosmology`` is given.
    little_h : float, optional
        Hubble parameter h (written in ``/Cosmology``; SWIFT units carry no h).
    cosmology : astropy FLRW, optional
        Default LambdaCDM(H0 = 100 h, Om0 0.3, Ode0 0.7, Ob0 0.048) for cosmological runs.
    units : dict, optional
        Code units ``{"length": cm, "mass": g, "velocity": cm/s}``; default :data:`SWIFT_UNITS`.
    hydrogen_mass_fraction : float
        Written as ``SPH:H_mass_fraction`` and HydroScheme "Hydrogen mass fraction"; default
        SWIFT's own, 1 - 0.248.
    equation_of_state : str
        HydroScheme "Equation of state" ("Ideal gas", "Isothermal gas").
    isothermal_internal_energy : unyt_quantity, specific energy, optional
        For "Isothermal gas": ``EoS:isothermal_internal_energy`` and "Thermal energy per unit mass".
    adiabatic_index : float
    periodic : bool
    adaptive_softening : bool
        Record ``--with-adaptive-softening`` in the configuration options.
    parameters : dict, optional
        More ``/Parameters`` entries ("Section:name" -> value), written as text like SWIFT does.
    cells : int
        If > 0, write a top-level cell table of ``cells**3`` cells (``/Cells``) and store the
        particles sorted by cell, as SWIFT does.
    nfiles : int
        Number of member files (a distributed snapshot).
    virtual : bool
        With ``nfiles > 1``, also write the virtual meta-file at ``path``.
    """
    path = os.fspath(path)
    frame = _swift_frame(boxsize=boxsize, time=time, kernel=kernel, scale_factor=scale_factor, little_h=little_h,
                         cosmology=cosmology, units=units)
    u = frame.u
    sets = {name: data for name, data in (("gas", gas), ("dark_matter", dark_matter), ("stars", stars),
                                          ("black_holes", black_holes)) if data is not None}
    counts = {name: _check_columns(name, data) for name, data in sets.items()}
    layout = _swift_order_and_ranges(sets, counts, u, frame.a_code, frame.box_code, cells, nfiles)
    eps_phys, eps_com = _swift_softenings(softening, comoving_softening, u, frame.a)
    u_iso_code = None
    if isothermal_internal_energy is not None:
        u_iso_code = _scalar(isothermal_internal_energy, "cm**2/s**2", "isothermal_internal_energy") / u["velocity"] ** 2
    params = _swift_parameters(periodic=periodic, eta=eta, x_h=hydrogen_mass_fraction, u=u, h_min_ratio=h_min_ratio,
                               eps_phys=eps_phys, eps_com=eps_com, u_iso_code=u_iso_code,
                               cosmological=frame.cosmological, h=frame.h, a=frame.a, parameters=parameters)
    run = _SwiftRun(_swift_initial_masses(sets, counts, u), eta, hydrogen_mass_fraction, equation_of_state, u_iso_code,
                    adiabatic_index, eps_phys, eps_com, params, adaptive_softening)
    member_paths = _member_paths(path, nfiles)
    for i, member in enumerate(member_paths):
        _write_swift_member(member, i, frame, run, sets, counts, layout, cells, nfiles)
    if nfiles > 1 and virtual:
        _write_swift_virtual(path, member_paths, sets, counts, layout[2], frame, run)


@dataclasses.dataclass(frozen=True)
class _SwiftFrame:
    """The code-unit frame of one SWIFT write: units, cosmology, time and box in code units."""

    u: dict  # code units {"length": cm, "mass": g, "velocity": cm/s}
    a: float  # scale factor
    cosmological: bool
    cosmology: object  # astropy FLRW, or None
    h: float  # little h (1.0 outside cosmological runs)
    z: float  # 1 / a - 1
    time_code: float  # time / (code length / code velocity)
    box_code: np.ndarray  # (3,) comoving box in code units
    kernel: object  # snapcheck.sph.kernels.Kernel

    @property
    def a_code(self) -> float:
        """The a that turns physical into the stored comoving values (1 outside cosmological runs)."""
        return self.a if self.cosmological else 1.0


@dataclasses.dataclass(frozen=True)
class _SwiftRun:
    """The run's settings that every member file's metadata records (code units)."""

    initial_mass: np.ndarray  # Header InitialMassTable
    eta: float
    x_h: float  # hydrogen mass fraction
    eos: str  # HydroScheme "Equation of state"
    u_iso_code: float | None  # isothermal internal energy
    gamma: float  # adiabatic index
    eps_phys: float | None  # maximal physical baryon softening
    eps_com: float | None  # comoving baryon softening
    params: dict  # /Parameters entries
    adaptive: bool  # --with-adaptive-softening


def _swift_frame(*, boxsize, time, kernel, scale_factor, little_h, cosmology, units) -> _SwiftFrame:
    """Code units, cosmology, time (default: the cosmology's age at a, or 0) and box of one SWIFT write."""
    u = dict(SWIFT_UNITS, **(units or {}))
    u_t = u["length"] / u["velocity"]
    a = float(scale_factor)
    cosmological = a != 1.0 or little_h is not None or cosmology is not None
    if cosmological and cosmology is None:
        cosmology = _default_cosmology(little_h)
    h = float(cosmology.H0.value / 100.0) if cosmological else 1.0
    z = 1.0 / a - 1.0
    if time is None:
        time_s = float(cosmology.age(z).to("s").value) if cosmological else 0.0
    else:
        time_s = _scalar(time, "s", "time")
    box = np.broadcast_to(np.asarray(unyt.unyt_array(boxsize).to("cm").d, dtype=float), (3,)).copy()
    box_code = box / u["length"] / (a if cosmological else 1.0)
    return _SwiftFrame(u, a, cosmological, cosmology, h, z, time_s / u_t, box_code, get_kernel(kernel))


def _write_swift_member(member, i, frame: _SwiftFrame, run: _SwiftRun, sets, counts, layout, cells, nfiles) -> None:
    """Member file ``i``: metadata, its share of each type's particles and (with cells) the cell table."""
    order, cell_of, ranges, file_of_cell = layout
    num_this, num_total = _swift_member_counts(sets, counts, ranges, i)
    with h5py.File(member, "w") as fh:
        _write_swift_metadata(fh, frame, run, num_this, num_total, nfiles, i, False)
        for name, data in sets.items():
            lo, hi = ranges[name][i]
            grp = fh.create_group(f"PartType{_SWIFT_TYPES[name]}")
            sel = order[name][lo:hi]
            for key, values in data.items():
                _write_swift_column(grp, key, values, sel, frame.u, frame.a_code)
        if cells > 0:
            _write_swift_cells(fh, sets, cell_of, order, ranges, file_of_cell, cells, frame.box_code, frame.u,
                               frame.a, frame.cosmological, i)


def _swift_order_and_ranges(sets, counts, u, a_code, box_code, cells, nfiles):
    """Order of each type's particles and the index range of each member file.

    Particles are ordered by top-level cell when ``cells > 0``, as SWIFT stores them.

    Returns
    -------
    order, cell_of : dict of numpy.ndarray
        Sort order and (with cells) cell index of each particle, by type.
    ranges : dict of list of (int, int)
        ``[lo, hi)`` into the ordered particles of each member file, by type.
    file_of_cell : numpy.ndarray or None
        Member file of each top-level cell (with cells).
    """
    order, cell_of = {}, {}
    for name, data in sets.items():
        if cells > 0:
            coords_code = _cgs(data["coordinates"]) / u["length"] / a_code
            cell_of[name], order[name] = _cell_order(coords_code, box_code, cells)
        else:
            order[name] = np.arange(counts[name])
    if cells <= 0:
        return order, cell_of, {name: _split(counts[name], nfiles) for name in sets}, None
    ncells = cells ** 3
    cell_chunks = _split(ncells, nfiles)
    file_of_cell = np.zeros(ncells, dtype=np.int32)
    for i, (lo, hi) in enumerate(cell_chunks):
        file_of_cell[lo:hi] = i
    ranges = {}
    for name in sets:
        sorted_cells = cell_of[name][order[name]]
        bounds = np.searchsorted(sorted_cells, [lo for lo, _ in cell_chunks] + [ncells])
        ranges[name] = [(int(bounds[i]), int(bounds[i + 1])) for i in range(nfiles)]
    return order, cell_of, ranges, file_of_cell


def _swift_initial_masses(sets, counts, u) -> np.ndarray:
    """Header ``InitialMassTable`` (code units): the median (initial) mass of each particle type."""
    initial_mass = np.zeros(7)
    for name, data in sets.items():
        key = "initial_masses" if "initial_masses" in data and name != "gas" else "masses"
        if key in data and counts[name]:
            initial_mass[_SWIFT_TYPES[name]] = float(np.median(_cgs(data[key]) / u["mass"]))
    return initial_mass


def _swift_softenings(softening, comoving_softening, u, a):
    """(maximal physical, comoving) baryon softening in code units; the comoving one defaults to physical / a."""
    eps_phys = None if softening is None else _scalar(softening, "cm", "softening") / u["length"]
    if comoving_softening is not None:
        return eps_phys, _scalar(comoving_softening, "cm", "comoving_softening") / u["length"]
    return eps_phys, (None if eps_phys is None else eps_phys / a)


def _swift_parameters(*, periodic, eta, x_h, u, h_min_ratio, eps_phys, eps_com, u_iso_code, cosmological, h, a,
                      parameters) -> dict:
    """The ``/Parameters`` entries ("Section:name" -> value) SWIFT would record for these settings."""
    params = {"InitialConditions:periodic": int(bool(periodic)), "SPH:resolution_eta": eta,
              "SPH:H_mass_fraction": x_h,
              "Snapshots:UnitLength_in_cgs": u["length"], "Snapshots:UnitMass_in_cgs": u["mass"],
              "Snapshots:UnitVelocity_in_cgs": u["velocity"]}
    if h_min_ratio is not None:
        params["SPH:h_min_ratio"] = float(h_min_ratio)
    if eps_phys is not None:
        params["Gravity:max_physical_baryon_softening"] = eps_phys
        params["Gravity:comoving_baryon_softening"] = eps_com
    if u_iso_code is not None:
        params["EoS:isothermal_internal_energy"] = u_iso_code
    if cosmological:
        params["Cosmology:h"] = h
        params["Cosmology:a_begin"] = a
    params.update(parameters or {})
    return params


def _swift_member_counts(sets, counts, ranges, i):
    """``NumPart_ThisFile`` and ``NumPart_Total`` of member file ``i``."""
    num_this = np.zeros(7, dtype=np.int64)
    num_total = np.zeros(7, dtype=np.int64)
    for name in sets:
        num_this[_SWIFT_TYPES[name]] = ranges[name][i][1] - ranges[name][i][0]
        num_total[_SWIFT_TYPES[name]] = counts[name]
    return num_this, num_total


def _swift_unit_attrs(obj, u: dict) -> None:
    u_t = u["length"] / u["velocity"]
    _set_attrs(obj, {"Unit mass in cgs (U_M)": np.array([u["mass"]]),
                     "Unit length in cgs (U_L)": np.array([u["length"]]),
                     "Unit time in cgs (U_t)": np.array([u_t]),
                     "Unit current in cgs (U_I)": np.array([1.0]),
                     "Unit temperature in cgs (U_T)": np.array([1.0])})


def _write_swift_metadata(fh, frame: _SwiftFrame, run: _SwiftRun, num_this, num_total, nfiles, this_file,
                          virtual) -> None:
    """Header, Units, Code, Cosmology, GravityScheme, HydroScheme and Parameters groups, as SWIFT writes them."""
    box_code, time_code, a, z, cosmological = frame.box_code, frame.time_code, frame.a, frame.z, frame.cosmological
    cosmology, h, u, k = frame.cosmology, frame.h, frame.u, frame.kernel
    initial_mass, eta, x_h, eos, u_iso_code = run.initial_mass, run.eta, run.x_h, run.eos, run.u_iso_code
    adaptive_index, eps_phys, eps_com, params, adaptive = run.gamma, run.eps_phys, run.eps_com, run.params, run.adaptive
    header = fh.create_group("Header")
    _set_attrs(header, {
        "BoxSize": np.asarray(box_code, dtype=np.float64), "Code": "SWIFT", "Dimension": np.array([3], dtype=np.int32),
        "NumPart_ThisFile": num_this, "NumPart_Total": (num_total % 2**32).astype(np.uint32),
        "NumPart_Total_HighWord": (num_total // 2**32).astype(np.uint32), "TotalNumberOfParticles": num_total,
        "MassTable": np.zeros(7), "InitialMassTable": initial_mass, "Time": np.array([time_code]),
        "Redshift": np.array([z if cosmological else 0.0]), "Scale-factor": np.array([a if cosmological else 1.0]),
        "NumFilesPerSnapshot": np.array([nfiles], dtype=np.int32), "ThisFile": np.array([this_file], dtype=np.int32),
        "NumPartTypes": np.array([7], dtype=np.int32), "Virtual": np.array([int(virtual)], dtype=np.int32),
        "RunName": "snapcheck.io.write.write_swift", "OutputType": "FullVolume",
        "Flag_Entropy_ICs": np.zeros(7, dtype=np.uint32),
    })
    header.create_dataset("PartTypeNames", data=np.array([b"Gas", b"DM", b"DMBackground", b"Sink", b"Stars",
                                                          b"BH", b"Neutrino"], dtype="S128"))
    _swift_unit_attrs(fh.create_group("Units"), u)
    _swift_unit_attrs(fh.create_group("InternalCodeUnits"), u)
    code = fh.create_group("Code")
    config = "'--with-hydro=sphenix --with-kernel=" + k.name.replace("_", "-") + \
        (" --with-adaptive-softening" if adaptive else "") + "'"
    _set_attrs(code, {"Code": "SWIFT", "Code Version": "snapcheck writer", "Configuration options": config})
    cosmo = fh.create_group("Cosmology")
    if cosmological:
        _set_attrs(cosmo, {
            "Cosmological run": np.array([1], dtype=np.int32), "h": np.array([h]),
            "Omega_m": np.array([float(cosmology.Om0)]), "Omega_lambda": np.array([float(cosmology.Ode0)]),
            "Omega_b": np.array([float(cosmology.Ob0 or 0.0)]), "Omega_k": np.array([float(cosmology.Ok0)]),
            "T_CMB_0 [K]": np.array([float(cosmology.Tcmb0.value)]), "w_0": np.array([-1.0]), "w_a": np.array([0.0]),
            "w": np.array([-1.0]), "Redshift": np.array([z]), "Scale-factor": np.array([a]),
        })
    else:
        _set_attrs(cosmo, {"Cosmological run": np.array([0], dtype=np.int32), "h": np.array([1.0])})
    grav = fh.create_group("GravityScheme")
    if eps_phys is not None:
        _set_attrs(grav, {
            "Comoving baryon softening length (Plummer equivalent)  [internal units]": np.array([eps_com]),
            "Maximal physical baryon softening length (Plummer equivalent) [internal units]": np.array([eps_phys]),
            "Comoving baryon softening length [internal units]": np.array([3.0 * eps_com]),
            "Maximal physical baryon softening length  [internal units]": np.array([3.0 * eps_phys]),
            "Softening style": "Wendland-C2",
        })
    hydro = fh.create_group("HydroScheme")
    hydro_attrs = {"Kernel function": _SWIFT_KERNEL_NAMES[k.name], "Kernel gamma": np.array([k.gamma_k], dtype=np.float32),
                   "Kernel eta": np.array([eta], dtype=np.float32),
                   "Kernel target N_ngb": np.array([4.0 / 3.0 * math.pi * (k.gamma_k * eta) ** 3], dtype=np.float32),
                   "Hydrogen mass fraction": np.array([x_h], dtype=np.float32), "Equation of state": eos,
                   "Adiabatic index": np.array([adaptive_index], dtype=np.float32), "Scheme": "snapcheck writer"}
    if u_iso_code is not None:
        hydro_attrs["Thermal energy per unit mass"] = np.array([u_iso_code], dtype=np.float32)
    _set_attrs(hydro, hydro_attrs)
    par = fh.create_group("Parameters")
    for key, value in params.items():
        par.attrs[key] = np.bytes_(repr(float(value)) if isinstance(value, float) else str(value))


def _write_swift_column(grp, key, values, sel, u, a):
    name = _SWIFT_NAMES.get(key, _camel(key))
    if isinstance(values, unyt.unyt_array) and values.units.dimensions != unyt.dimensions.dimensionless:
        L, M, T_, K = _dims(values)
        a_exp = _SWIFT_A_EXPONENT.get(key, 0.0)
        u_t = u["length"] / u["velocity"]
        code = u["length"] ** L * u["mass"] ** M * u_t ** T_
        stored = _cgs(values)[sel] / (code * a ** a_exp)
        ds = grp.create_dataset(name, data=stored)
    else:
        data = np.asarray(values.d if isinstance(values, unyt.unyt_array) else values)[sel]
        if key == "particle_ids":
            data = data.astype(np.uint64)
        L = M = T_ = K = 0.0
        a_exp = 0.0
        ds = grp.create_dataset(name, data=data)
    if ds.dtype.kind == "f" or key != "particle_ids":
        _set_attrs(ds, {"U_M exponent": np.array([M], dtype=np.float32), "U_L exponent": np.array([L], dtype=np.float32),
                        "U_t exponent": np.array([T_], dtype=np.float32), "U_I exponent": np.array([0.0], dtype=np.float32),
                        "U_T exponent": np.array([K], dtype=np.float32),
                        "a-scale exponent": np.array([a_exp], dtype=np.float32),
                        "h-scale exponent": np.array([0.0], dtype=np.float32),
                        "Value stored as physical": np.array([0], dtype=np.uint8),
                        "Description": f"{key} (written by snapcheck)"})
    else:
        _set_attrs(ds, {"U_M exponent": np.array([0.0], dtype=np.float32), "U_L exponent": np.array([0.0], dtype=np.float32),
                        "U_t exponent": np.array([0.0], dtype=np.float32), "U_I exponent": np.array([0.0], dtype=np.float32),
                        "U_T exponent": np.array([0.0], dtype=np.float32),
                        "a-scale exponent": np.array([0.0], dtype=np.float32),
                        "h-scale exponent": np.array([0.0], dtype=np.float32), "Description": "Unique IDs"})


def _write_swift_cells(fh, sets, cell_of, order, ranges, file_of_cell, cells, box_code, u, a, cosmological, this_file):
    ncells = cells ** 3
    size = box_code / cells
    grid = np.indices((cells, cells, cells)).reshape(3, -1).T
    grp = fh.create_group("Cells")
    meta = grp.create_group("Meta-data")
    _set_attrs(meta, {"dimension": np.array([cells] * 3, dtype=np.int32), "nr_cells": np.array([ncells], dtype=np.int32),
                      "size": size})
    grp.create_dataset("Centres", data=(grid + 0.5) * size)
    for sub in ("Counts", "Files", "OffsetsInFile", "MinPositions", "MaxPositions"):
        grp.create_group(sub)
    for name, data in sets.items():
        group = f"PartType{_SWIFT_TYPES[name]}"
        sorted_cells = cell_of[name][order[name]]
        counts = np.bincount(sorted_cells, minlength=ncells).astype(np.int64)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        file_start = np.array([ranges[name][f][0] for f in range(len(ranges[name]))])
        offsets = starts - file_start[file_of_cell]
        coords = _cgs(data["coordinates"])[order[name]] / u["length"] / (a if cosmological else 1.0)
        lo = (grid * size).astype(np.float64)
        hi = lo + size
        mins, maxs = lo.copy(), hi.copy()
        for c in np.flatnonzero(counts):
            chunk = coords[starts[c]:starts[c] + counts[c]]
            mins[c], maxs[c] = chunk.min(axis=0), chunk.max(axis=0)
        grp["Counts"].create_dataset(group, data=counts)
        grp["Files"].create_dataset(group, data=file_of_cell.astype(np.int32))
        grp["OffsetsInFile"].create_dataset(group, data=offsets.astype(np.int64))
        grp["MinPositions"].create_dataset(group, data=mins)
        grp["MaxPositions"].create_dataset(group, data=maxs)


def _write_swift_virtual(path, member_paths, sets, counts, ranges, frame: _SwiftFrame, run: _SwiftRun) -> None:
    """SWIFT's virtual meta-file at ``path``: the members' datasets as one virtual dataset per field."""
    num_total = np.zeros(7, dtype=np.int64)
    for name in sets:
        num_total[_SWIFT_TYPES[name]] = counts[name]
    with h5py.File(path, "w") as fh:
        _write_swift_metadata(fh, frame, run, num_total, num_total, 1, 0, True)
        fh["Header"].attrs["NumFilesPerSnapshot"] = np.array([len(member_paths)], dtype=np.int32)
        with h5py.File(member_paths[0], "r") as first:
            for name in sets:
                group = f"PartType{_SWIFT_TYPES[name]}"
                out = fh.create_group(group)
                for dname, ds in first[group].items():
                    layout = h5py.VirtualLayout(shape=(counts[name],) + ds.shape[1:], dtype=ds.dtype)
                    offset = 0
                    for i, member in enumerate(member_paths):
                        n = ranges[name][i][1] - ranges[name][i][0]
                        if n == 0:
                            continue
                        source = h5py.VirtualSource(os.path.basename(member), f"{group}/{dname}",
                                                    shape=(n,) + ds.shape[1:])
                        layout[offset:offset + n] = source
                        offset += n
                    vds = out.create_virtual_dataset(dname, layout)
                    for key, value in ds.attrs.items():
                        vds.attrs[key] = value
            if "Cells" in first:
                first.copy("Cells", fh)


# ---------------------------------------------------------------------------------------------
# Gadget family
_GADGET_NAMES = {
    "coordinates": "Coordinates", "velocities": "Velocities", "masses": "Masses", "particle_ids": "ParticleIDs",
    "densities": "Density", "kernel_support": "SmoothingLength", "internal_energies": "InternalEnergy",
    "temperatures": "Temperature", "electron_abundances": "ElectronAbundance", "birth_times": "StellarFormationTime",
    "birth_scale_factors": "StellarFormationTime", "initial_masses": "InitialMass", "pressures": "Pressure",
    "potentials": "Potential", "metallicities": "Metallicity", "star_formation_rates": "StarFormationRate",
}
_FLAVOUR_NAMES = {
    "EAGLE": {"velocities": "Velocity", "masses": "Mass", "hydrogen_mass_fractions": "ElementAbundance/Hydrogen"},
    "Arepo": {"birth_scale_factors": "GFM_StellarFormationTime", "birth_times": "GFM_StellarFormationTime",
              "initial_masses": "GFM_InitialMass", "element_mass_fractions": "GFM_Metals",
              "metallicities": "GFM_Metallicity"},
}


@dataclasses.dataclass(frozen=True)
class _GadgetFrame:
    """The code-unit frame of one Gadget-family file set: units, cosmology, time and box in code units."""

    flavour: str
    u: dict  # code units {"length": cm, "mass": g, "velocity": cm/s}
    a: float  # scale factor
    cosmological: bool
    cosmology: object  # astropy FLRW, or None
    h: float  # little h of the cosmology (1.0 outside cosmological runs)
    z: float  # redshift (0.0 outside cosmological runs)
    time_code: float  # Header/Time: a in cosmological runs, else time / (code length / code velocity)
    box_code: float  # side of the cubic box in code units (comoving, /h in cosmological runs)
    kernel: object  # snapcheck.sph.kernels.Kernel

    @property
    def u_t(self) -> float:
        """Code time unit [s]: code length / code velocity."""
        return self.u["length"] / self.u["velocity"]


def _gadget_frame(flavour, *, boxsize, time, kernel, scale_factor, little_h, cosmology, units) -> _GadgetFrame:
    """Code units, cosmology, Header/Time and the cubic box in code units of one Gadget-family write."""
    u = dict(GADGET_UNITS, **(units or {}))
    a = float(scale_factor)
    cosmological = a != 1.0 or little_h is not None or cosmology is not None
    if cosmological and cosmology is None:
        cosmology = _default_cosmology(little_h)
    h = float(cosmology.H0.value / 100.0) if cosmological else 1.0
    u_t = u["length"] / u["velocity"]
    if cosmological:
        time_code = a
    else:
        time_code = (_scalar(time, "s", "time") / u_t) if time is not None else 0.0
    box = np.broadcast_to(np.asarray(unyt.unyt_array(boxsize).to("cm").d, dtype=float), (3,))
    if not np.allclose(box, box[0]):
        raise InvalidParameterError("boxsize", boxsize, "Gadget-family files need a cubic box")
    box_code = float(box[0]) / u["length"] * (h / a if cosmological else 1.0)
    return _GadgetFrame(flavour, u, a, cosmological, cosmology, h, 1.0 / a - 1.0 if cosmological else 0.0,
                        time_code, box_code, get_kernel(kernel))


def _gadget_particle_sets(frame: _GadgetFrame, columns: dict, mass_table):
    """The columns to write per type, their counts and Header/MassTable (code units).

    Arepo files carry no smoothing length; the others store the support ``gamma_k h`` as
    ``kernel_support``. Types in ``mass_table`` lose their ``masses`` column to the table.
    """
    sets = {name: dict(data) for name, data in columns.items() if data is not None}
    counts = {name: _check_columns(name, data) for name, data in sets.items()}
    if "gas" in sets:
        g = sets["gas"]
        if frame.flavour == "Arepo":
            g.pop("smoothing_lengths", None)
            g.pop("kernel_support", None)
        elif "smoothing_lengths" in g and "kernel_support" not in g:
            g["kernel_support"] = g.pop("smoothing_lengths") * frame.kernel.gamma_k
    table = np.zeros(6)
    for name, value in dict(mass_table or {}).items():
        table[_GADGET_TYPES[name]] = _scalar(value, "g", f"mass_table[{name}]") / frame.u["mass"] * frame.h
        sets[name].pop("masses", None)
    return sets, counts, table


_GADGET_SOFTENING_KEYS = {  # flavour: (comoving, maximal physical) softening parameter, softening class keys
    "Gadget-4": ("SofteningComovingClass0", "SofteningMaxPhysClass0", "SofteningClassOfPartType{}"),
    "Arepo": ("SofteningComovingType0", "SofteningMaxPhysType0", "SofteningTypeOfPartType{}"),
    "GIZMO": ("Softening_Type0", "Softening_Type0_MaxPhysLimit", None),
}


def _gadget_parameters(frame: _GadgetFrame, *, softening, comoving_softening, des_num_ngb, min_gas_hsml_fractional,
                       parameters) -> dict:
    """The ``/Parameters`` (or EAGLE ``/RuntimePars``) entries in code units for these settings."""
    u, h, flavour = frame.u, frame.h, frame.flavour
    eps = None if softening is None else _scalar(softening, "cm", "softening") / u["length"] * h
    if comoving_softening is not None:
        eps_com = _scalar(comoving_softening, "cm", "comoving_softening") / u["length"] * h
    else:
        eps_com = None if eps is None else eps / frame.a
    params = {}
    if eps is not None:
        comoving_key, phys_key, class_key = _GADGET_SOFTENING_KEYS.get(
            flavour, ("SofteningGas", "SofteningGasMaxPhys", None))
        params.update({comoving_key: eps_com, phys_key: eps})
        if class_key is not None:
            params.update({class_key.format(t): 0 for t in range(6)})
    if des_num_ngb is not None:
        params["DesNumNgb"] = des_num_ngb
    if min_gas_hsml_fractional is not None:
        params["MinGasHsmlFractional"] = float(min_gas_hsml_fractional)
    if flavour in ("Gadget-4", "Arepo", "EAGLE"):
        params.update({"ComovingIntegrationOn": int(frame.cosmological), "HubbleParam": h, "BoxSize": frame.box_code,
                       "UnitLength_in_cm": u["length"], "UnitMass_in_g": u["mass"],
                       "UnitVelocity_in_cm_per_s": u["velocity"]})
        if frame.cosmological:
            params.update({"Omega0": float(frame.cosmology.Om0), "OmegaLambda": float(frame.cosmology.Ode0),
                           "OmegaBaryon": float(frame.cosmology.Ob0 or 0.0)})
    params.update(parameters or {})
    return params


def _gadget_header_attrs(frame: _GadgetFrame, table, num_this, num_total, nfiles: int, write_units: bool) -> dict:
    """The ``/Header`` attributes of one member file, in the flavour's convention."""
    flavour, u, cosmological, cosmology = frame.flavour, frame.u, frame.cosmological, frame.cosmology
    hattrs = {"BoxSize": frame.box_code, "MassTable": table, "NumPart_ThisFile": num_this,
              "NumPart_Total": num_total, "NumFilesPerSnapshot": np.int32(nfiles), "Time": float(frame.time_code),
              "Redshift": float(frame.z),
              "SnapcheckWriter": f"snapcheck.io.write ({flavour})"}  # snapcheck.outputs recognises its files
    if flavour != "Gadget-4":
        hattrs.update({"NumPart_ThisFile": num_this.astype(np.uint32),
                       "NumPart_Total": (num_total % 2**32).astype(np.uint32),
                       "NumPart_Total_HighWord": (num_total // 2**32).astype(np.uint32),
                       "HubbleParam": frame.h, "Omega0": float(cosmology.Om0) if cosmological else 0.0,
                       "OmegaLambda": float(cosmology.Ode0) if cosmological else 0.0,
                       "Flag_Sfr": np.int32(0), "Flag_Cooling": np.int32(0), "Flag_Feedback": np.int32(0),
                       "Flag_StellarAge": np.int32(0), "Flag_Metals": np.int32(0),
                       "Flag_DoublePrecision": np.int32(1)})
    if flavour == "EAGLE":
        hattrs["ExpansionFactor"] = frame.a
        hattrs["OmegaBaryon"] = float(cosmology.Ob0 or 0.0) if cosmological else 0.0
    if flavour == "GIZMO":
        hattrs["GIZMO_version"] = np.int32(2022)
        hattrs["ComovingIntegrationOn"] = np.int32(int(cosmological))
        if write_units:
            hattrs.update({"UnitLength_In_CGS": u["length"], "UnitMass_In_CGS": u["mass"],
                           "UnitVelocity_In_CGS": u["velocity"]})
    if flavour == "Arepo":
        hattrs.update({"UnitLength_in_cm": u["length"], "UnitMass_in_g": u["mass"],
                       "UnitVelocity_in_cm_per_s": u["velocity"]})
    return hattrs


def _write_gadget_run_groups(fh, frame: _GadgetFrame, params: dict, isothermal: bool) -> None:
    """``/Config``, ``/Parameters`` or EAGLE's ``/RuntimePars``, ``/Units`` and ``/Constants`` of one member file.

    GIZMO and Gadget-2 get a ``/Parameters`` group only when there is something to put in it.
    """
    flavour, u = frame.flavour, frame.u
    if flavour in ("Gadget-4", "Arepo"):
        config = {"PERIODIC": "", _GADGET_KERNEL_FLAGS[frame.kernel.name]: ""} if flavour == "Gadget-4" else \
            {"PERIODIC": "", "VORONOI": ""}
        if isothermal:
            config["ISOTHERM_EQS"] = ""
        _set_attrs(fh.create_group("Config"), config)
    if flavour == "EAGLE":
        _set_attrs(fh.create_group("RuntimePars"), params)
        _set_attrs(fh.create_group("Units"), {"UnitLength_in_cm": u["length"], "UnitMass_in_g": u["mass"],
                                              "UnitVelocity_in_cm_per_s": u["velocity"], "UnitTime_in_s": frame.u_t})
        _set_attrs(fh.create_group("Constants"), {"PROTONMASS": 1.6726e-24})
    elif flavour in ("Gadget-4", "Arepo") or params:
        _set_attrs(fh.create_group("Parameters"), params)


def _write_gadget_family(path, flavour, *, boxsize, time, gas, dark_matter, stars, black_holes, softening,
                         comoving_softening, des_num_ngb, kernel, scale_factor, little_h, cosmology, units, nfiles,
                         min_gas_hsml_fractional, mass_table, isothermal, write_units, parameters):
    """Write the member files of one Gadget-family snapshot (the ``write_*`` functions below document the arguments)."""
    frame = _gadget_frame(flavour, boxsize=boxsize, time=time, kernel=kernel, scale_factor=scale_factor,
                          little_h=little_h, cosmology=cosmology, units=units)
    sets, counts, table = _gadget_particle_sets(
        frame, {"gas": gas, "dark_matter": dark_matter, "stars": stars, "black_holes": black_holes}, mass_table)
    ranges = {name: _split(counts[name], nfiles) for name in sets}
    params = _gadget_parameters(frame, softening=softening, comoving_softening=comoving_softening,
                                des_num_ngb=des_num_ngb, min_gas_hsml_fractional=min_gas_hsml_fractional,
                                parameters=parameters)
    names = dict(_GADGET_NAMES, **_FLAVOUR_NAMES.get(flavour, {}))
    for i, member in enumerate(_member_paths(os.fspath(path), nfiles)):
        num_this = np.zeros(6, dtype=np.uint64)
        num_total = np.zeros(6, dtype=np.uint64)
        for name in sets:
            num_this[_GADGET_TYPES[name]] = ranges[name][i][1] - ranges[name][i][0]
            num_total[_GADGET_TYPES[name]] = counts[name]
        with h5py.File(member, "w") as fh:
            _set_attrs(fh.create_group("Header"),
                       _gadget_header_attrs(frame, table, num_this, num_total, nfiles, write_units))
            _write_gadget_run_groups(fh, frame, params, isothermal)
            for name, data in sets.items():
                lo, hi = ranges[name][i]
                grp = fh.create_group(f"PartType{_GADGET_TYPES[name]}")
                for key, values in data.items():
                    _write_gadget_column(grp, flavour, key, names.get(key, _camel(key)), values, lo, hi, frame.u,
                                         frame.a, frame.h, frame.cosmological)


def _write_gadget_column(grp, flavour, key, dname, values, lo, hi, u, a, h, cosmological):
    is_quantity = isinstance(values, unyt.unyt_array) and values.units.dimensions != unyt.dimensions.dimensionless
    if key == "birth_scale_factors":
        is_quantity = False
    if is_quantity:
        L, M, T_, K = _dims(values)
        V = -T_
        Lc = L + T_  # code length exponent once time = length / velocity
        if K:
            a_exp = h_exp = 0.0
            to_cgs = 1.0
        else:
            a_exp, h_exp = _GADGET_COSMO.get(key, (0.0, 0.0))
            if not cosmological:
                a_exp = h_exp = 0.0
            to_cgs = u["length"] ** Lc * u["mass"] ** M * u["velocity"] ** V
        data = _cgs(values)[lo:hi] / (to_cgs * a ** a_exp * h ** h_exp)
    else:
        data = np.asarray(values.d if isinstance(values, unyt.unyt_array) else values)[lo:hi]
        if key == "particle_ids":
            data = data.astype(np.uint64 if flavour != "Gadget-4" else np.uint32)
    ds = grp.create_dataset(dname, data=data)
    if not is_quantity:
        if flavour == "EAGLE" and ds.dtype.kind == "f":
            _set_attrs(ds, {"CGSConversionFactor": 1.0, "aexp-scale-exponent": 0.0, "h-scale-exponent": 0.0})
        return
    if flavour in ("Gadget-4", "Arepo"):
        _set_attrs(ds, {"to_cgs": to_cgs, "a_scaling": a_exp, "h_scaling": h_exp, "length_scaling": float(Lc),
                        "mass_scaling": float(M), "velocity_scaling": float(V)})
    elif flavour == "EAGLE":
        _set_attrs(ds, {"CGSConversionFactor": to_cgs, "aexp-scale-exponent": a_exp, "h-scale-exponent": h_exp,
                        "VarDescription": f"{key} (written by snapcheck)"})


def write_gadget4(path, *, boxsize, time=None, gas: dict, dark_matter: dict | None = None, stars: dict | None = None,
                  black_holes: dict | None = None, softening=None, comoving_softening=None, des_num_ngb: int | None = 64,
                  kernel: str = "cubic_spline", scale_factor: float = 1.0, little_h=None, cosmology=None,
                  units: dict | None = None, nfiles: int = 1, min_gas_hsml_fractional=None, mass_table=None,
                  isothermal: bool = False, parameters: dict | None = None) -> None:
    """Write a Gadget-4-like snapshot (``/Parameters`` units, per-field ``to_cgs``, ``a_scaling``, ``h_scaling``).

    Parameters
    ----------
    path : str or os.PathLike
        Output file; with ``nfiles > 1`` the members ``stem.0.hdf5 ... stem.N-1.hdf5``.
    boxsize : unyt_quantity, length
        Physical side of the cubic box.
    time : unyt_quantity, time, optional
        Simulation time of a non-cosmological run (cosmological runs store a in Header/Time).
    gas, dark_matter, stars, black_holes : dict of str to unyt_array
        Columns in physical units; ``smoothing_lengths`` is SWIFT's h and is stored as the
        support ``gamma_k h`` (or give ``kernel_support``).
    softening : unyt_quantity, length
        Plummer-equivalent physical softening (``SofteningMaxPhysClass0``).
    comoving_softening : unyt_quantity, length, optional
        ``SofteningComovingClass0`` (physical length at a = 1); default ``softening / a``.
    des_num_ngb : int or None
        ``DesNumNgb``.
    kernel : str
        Recorded as a ``*_KERNEL`` Config option.
    scale_factor, little_h, cosmology
        As in :func:`write_swift`; positions then carry a^1 h^-1, masses h^-1, etc.
    units : dict, optional
        Code units; default :data:`GADGET_UNITS`.
    nfiles : int
        Number of member files.
    min_gas_hsml_fractional : float, optional
        ``MinGasHsmlFractional`` (Gadget-2/3 style minimum smoothing length).
    mass_table : dict, optional
        ``{"dark_matter": unyt_quantity}``: store these types' masses in Header/MassTable instead.
    isothermal : bool
        Record ``ISOTHERM_EQS`` in Config.
    parameters : dict, optional
        More ``/Parameters`` entries.
    """
    _write_gadget_family(path, "Gadget-4", boxsize=boxsize, time=time, gas=gas, dark_matter=dark_matter, stars=stars,
                         black_holes=black_holes, softening=softening, comoving_softening=comoving_softening,
                         des_num_ngb=des_num_ngb, kernel=kernel, scale_factor=scale_factor, little_h=little_h,
                         cosmology=cosmology, units=units, nfiles=nfiles, min_gas_hsml_fractional=min_gas_hsml_fractional,
                         mass_table=mass_table, isothermal=isothermal, write_units=True, parameters=parameters)


def write_arepo(path, *, boxsize, time=None, gas: dict, dark_matter=None, stars=None, black_holes=None, softening=None,
                comoving_softening=None, scale_factor: float = 1.0, little_h=None, cosmology=None, units=None,
                nfiles: int = 1, mass_table=None, parameters=None) -> None:
    """Write an Arepo/IllustrisTNG-like snapshot.

    No ``SmoothingLength``, ``VORONOI`` in Config,
    per-field ``to_cgs``/``a_scaling``/``h_scaling``, units in the Header, ``GFM_*`` star fields.

    Parameters are those of :func:`write_gadget4`; ``smoothing_lengths`` is dropped if given.
    """
    _write_gadget_family(path, "Arepo", boxsize=boxsize, time=time, gas=gas, dark_matter=dark_matter, stars=stars,
                         black_holes=black_holes, softening=softening, comoving_softening=comoving_softening,
                         des_num_ngb=None, kernel="cubic_spline", scale_factor=scale_factor, little_h=little_h,
                         cosmology=cosmology, units=units, nfiles=nfiles, min_gas_hsml_fractional=None,
                         mass_table=mass_table, isothermal=False, write_units=True, parameters=parameters)


def write_eagle(path, *, boxsize, time=None, gas: dict, dark_matter=None, stars=None, black_holes=None, softening=None,
                comoving_softening=None, des_num_ngb: int | None = 58, min_gas_hsml_fractional=None,
                scale_factor: float = 1.0, little_h=None, cosmology=None, units=None, nfiles: int = 1,
                mass_table=None, parameters=None) -> None:
    """Write an EAGLE-like (Gadget-3) snapshot.

    ``/RuntimePars``, ``/Units``, per-field
    ``CGSConversionFactor``, ``aexp-scale-exponent``, ``h-scale-exponent``; EAGLE names (``Mass``,
    ``Velocity``, ``ElementAbundance/Hydrogen`` from ``hydrogen_mass_fractions``).

    Parameters are those of :func:`write_gadget4` (the softening goes to ``SofteningGas`` and
    ``SofteningGasMaxPhys``); the kernel is EAGLE's Wendland C2.
    """
    _write_gadget_family(path, "EAGLE", boxsize=boxsize, time=time, gas=gas, dark_matter=dark_matter, stars=stars,
                         black_holes=black_holes, softening=softening, comoving_softening=comoving_softening,
                         des_num_ngb=des_num_ngb, kernel="wendland_c2", scale_factor=scale_factor, little_h=little_h,
                         cosmology=cosmology, units=units, nfiles=nfiles, min_gas_hsml_fractional=min_gas_hsml_fractional,
                         mass_table=mass_table, isothermal=False, write_units=True, parameters=parameters)


def write_gizmo(path, *, boxsize, time=None, gas: dict, dark_matter=None, stars=None, black_holes=None,
                scale_factor: float = 1.0, little_h=None, cosmology=None, units=None, write_units: bool = True,
                nfiles: int = 1, mass_table=None, parameters=None) -> None:
    """Write a GIZMO-like snapshot.

    ``Header/GIZMO_version``, optional ``UnitLength_In_CGS``... in
    the Header, no per-field unit attributes (Gadget-2 conventions), support in ``SmoothingLength``.

    ``parameters`` (e.g. ``{"Softening_Type0": ..., "DesNumNgb": 32}``, code units) are written
    in a ``/Parameters`` group, which GIZMO itself does not write.
    """
    _write_gadget_family(path, "GIZMO", boxsize=boxsize, time=time, gas=gas, dark_matter=dark_matter, stars=stars,
                         black_holes=black_holes, softening=None, comoving_softening=None, des_num_ngb=None,
                         kernel="cubic_spline", scale_factor=scale_factor, little_h=little_h, cosmology=cosmology,
                         units=units, nfiles=nfiles, min_gas_hsml_fractional=None, mass_table=mass_table,
                         isothermal=False, write_units=write_units, parameters=parameters)


def write_gadget2(path, *, boxsize, time=None, gas: dict, dark_matter=None, stars=None, black_holes=None,
                  scale_factor: float = 1.0, little_h=None, cosmology=None, units=None, nfiles: int = 1,
                  mass_table=None) -> None:
    """Write a plain Gadget-2 HDF5 snapshot: a Header and particle groups only (no units recorded).

    Values are converted to ``units`` (default :data:`GADGET_UNITS`, Gadget-2's documented
    defaults); read it back with ``snapcheck.open(path, units=...)`` if other units were used.
    """
    _write_gadget_family(path, "Gadget-2", boxsize=boxsize, time=time, gas=gas, dark_matter=dark_matter, stars=stars,
                         black_holes=black_holes, softening=None, comoving_softening=None, des_num_ngb=None,
                         kernel="cubic_spline", scale_factor=scale_factor, little_h=little_h, cosmology=cosmology,
                         units=units, nfiles=nfiles, min_gas_hsml_fractional=None, mass_table=mass_table,
                         isothermal=False, write_units=False, parameters=None)


def is_snapcheck_snapshot(path) -> bool:
    """Whether ``path`` is an HDF5 snapshot written by :mod:`snapcheck.io.write` (``synth``, ``demo``).

    Recognised by the header: SWIFT-like files carry ``Header/RunName =
    "snapcheck.io.write.write_swift"``, Gadget-like files ``Header/SnapcheckWriter``.
    """
    try:
        with h5py.File(path, "r") as fh:
            header = fh.get("Header")
            if header is None:
                return False
            attrs = header.attrs
            if "SnapcheckWriter" in attrs:
                return True
            run = attrs.get("RunName")
            if isinstance(run, bytes):
                run = run.decode("utf-8", "replace")
            return isinstance(run, str) and run.startswith("snapcheck.io.write")
    except (OSError, KeyError, ValueError, TypeError, RuntimeError):  # not HDF5, unreadable: not ours
        return False
