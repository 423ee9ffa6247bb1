"""A small SOAP catalogue of the ``swift_cosmo`` fixture, written with SOAP's layout (no SOAP fixture exists).

SOAP (SWIFTSIM/SOAP) writes ``halo_properties_NNNN.hdf5`` (``SOAP/core/combine_chunks.py``: a
``Header`` with the snapshot's ``BoxSize``, ``Redshift``, ``Scale-factor``, ``Time`` and
``OutputType`` "SOAP"; ``Cosmology`` and ``Units`` copied from the snapshot; ``Parameters`` with
``membership_filename``; ``InputHalos/HaloCatalogueIndex`` and ``InputHalos/HaloCentre``;
``BoundSubhalo/*``, ``SO/200_crit/*``; every dataset with SWIFT's unit attributes) and one
membership file per snapshot file (``SOAP/group_membership.py``: ``PartTypeN/GroupNr_bound``, the
``HaloCatalogueIndex`` of the halo a particle is bound to or -1, in the snapshot's row order;
``Header/OutputType`` "Membership"). Here the "subhaloes" are SWIFT's own FoF groups at z = 2.5
(``fof_output_0003.hdf5``), given non-trivial catalogue indices, so every number is known.
"""

from __future__ import annotations

import h5py
import numpy as np

NO_GROUP = 2147483647


def catalogue_index(group_ids: np.ndarray) -> np.ndarray:
    """The SOAP ``HaloCatalogueIndex`` given to SWIFT group ``g`` (not its position: the reader must map it)."""
    return 3 * np.asarray(group_ids, np.int64) + 7


def _unit_attrs(ds, cgs: float, a_exponent: float, length_exponent: float, mass_exponent: float, a: float) -> None:
    ds.attrs["Conversion factor to CGS (not including cosmological corrections)"] = [cgs]
    ds.attrs["Conversion factor to physical CGS (including cosmological corrections)"] = [cgs * a ** a_exponent]
    ds.attrs["U_L exponent"] = [length_exponent]
    ds.attrs["U_M exponent"] = [mass_exponent]
    for sym in ("I", "T", "t"):
        ds.attrs[f"U_{sym} exponent"] = [0.0]
    ds.attrs["a-scale exponent"] = [a_exponent]
    ds.attrs["h-scale exponent"] = [0.0]
    ds.attrs["Value stored as physical"] = [0]
    ds.attrs["Property can be converted to comoving"] = [1]


def write_soap(directory, snapshot_members, fof_catalogue, *, membership: bool = True) -> str:
    """Write ``halo_properties_0003.hdf5`` (and ``membership_0003/membership_0003.{i}.hdf5``) into ``directory``."""
    with h5py.File(fof_catalogue, "r") as fof:
        ids = fof["Groups/GroupIDs"][...]
        centres = fof["Groups/Centres"][...]
        masses = fof["Groups/Masses"][...]
        radii = fof["Groups/Radii"][...]
        length_cgs = float(fof["Groups/Centres"].attrs["Conversion factor to CGS (not including cosmological corrections)"][0])
        mass_cgs = float(fof["Groups/Masses"].attrs["Conversion factor to CGS (not including cosmological corrections)"][0])
    index = catalogue_index(ids)
    counts = {0: np.zeros(ids.size, np.int64), 1: np.zeros(ids.size, np.int64)}
    member_pattern = f"{directory}/membership_0003/membership_0003.{{file_nr}}.hdf5"
    if membership:
        (directory / "membership_0003").mkdir()
    for i, member in enumerate(snapshot_members):
        with h5py.File(member, "r") as snap:
            header = dict(snap["Header"].attrs)
            cosmology, units = dict(snap["Cosmology"].attrs), dict(snap["Units"].attrs)
            groups = {t: snap[f"PartType{t}/FOFGroupIDs"][...].astype(np.int64) for t in (0, 1)}
        nr = {}
        for t, g in groups.items():
            pos = np.searchsorted(ids, g)
            hit = (pos < ids.size) & (ids[np.minimum(pos, ids.size - 1)] == g) & (g != NO_GROUP)
            nr[t] = np.where(hit, index[np.minimum(pos, ids.size - 1)], -1)
            counts[t] += np.bincount(pos[hit], minlength=ids.size)
        if membership:
            with h5py.File(member_pattern.format(file_nr=i), "w") as out:
                out.create_group("Header").attrs.update({"OutputType": "Membership", "Code": "SOAP",
                                                         "NumFilesPerSnapshot": [len(snapshot_members)]})
                for t, values in nr.items():
                    ds = out.create_dataset(f"PartType{t}/GroupNr_bound", data=values.astype(np.int32))
                    ds.attrs["Description"] = "Index of halo in which this particle is a bound member, or -1 if none"
    a = float(np.atleast_1d(header["Scale-factor"])[0])
    path = directory / "halo_properties_0003.hdf5"
    with h5py.File(path, "w") as out:
        h = out.create_group("Header")
        for key in ("BoxSize", "Dimension", "NumPartTypes", "Redshift", "RunName", "Scale-factor", "Time"):
            h.attrs[key] = header[key]
        h.attrs.update({"Code": "SOAP", "OutputType": "SOAP", "NumSubhalos_Total": [ids.size],
                        "NumSubhalos_ThisFile": [ids.size], "NumFilesPerSnapshot": [1]})
        out.create_group("Cosmology").attrs.update(cosmology)
        out.create_group("Units").attrs.update(units)
        out.create_group("Parameters").attrs.update({"membership_filename": member_pattern, "snapshot_nr": 3,
                                                     "halo_format": "HBTplus"})
        _unit_attrs(out.create_dataset("InputHalos/HaloCatalogueIndex", data=index), 1.0, 0.0, 0.0, 0.0, a)
        _unit_attrs(out.create_dataset("InputHalos/HaloCentre", data=centres), length_cgs, 1.0, 1.0, 0.0, a)
        out.create_dataset("InputHalos/IsCentral", data=np.ones(ids.size, np.int32))
        _unit_attrs(out.create_dataset("BoundSubhalo/TotalMass", data=masses), mass_cgs, 0.0, 0.0, 1.0, a)
        out.create_dataset("BoundSubhalo/NumberOfGasParticles", data=counts[0].astype(np.int32))
        out.create_dataset("BoundSubhalo/NumberOfDarkMatterParticles", data=counts[1].astype(np.int32))
        _unit_attrs(out.create_dataset("SO/200_crit/TotalMass", data=masses), mass_cgs, 0.0, 0.0, 1.0, a)
        _unit_attrs(out.create_dataset("SO/200_crit/SORadius", data=radii.astype(np.float64)), length_cgs, 1.0, 1.0, 0.0, a)
    return str(path)
