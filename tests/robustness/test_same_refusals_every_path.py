"""Every file the in-memory audit refuses, the chunked, region and Dask audits refuse the same way.

Each case breaks a small multi-file SWIFT snapshot (2 members, a virtual file, 4^3 cells) or a
Gadget-4 set (no cell table: the binning pass) in one way: values the audit uses (densities,
smoothing lengths, masses, positions; one member only), or SWIFT's cell table (counts, offsets,
files, bounds). The audit is then run in memory, chunked on the serial loop (``memory_limit``),
on a region (``--region``, the whole box) and, for a few cases, on a one-worker Dask cluster: the
same error class and the same one-line message, naming the file and the dataset, every time; and
through the command line the same exit status 2 and stderr line.
"""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest
import unyt
from snapcheck_testing.in_process import run_main

import snapcheck
from snapcheck.errors import SnapcheckError

BOX = 4.0  # kpc
N = 3000


def _write(directory, code: str):
    from snapcheck.io.write import write_gadget4, write_swift

    rng = np.random.default_rng(3)
    x = rng.random((N, 3)) * BOX
    rho = N * 1e5 / BOX**3
    h = 1.2348 * (1e5 / rho) ** (1 / 3)
    gas = {"coordinates": unyt.unyt_array(x, "kpc"), "masses": unyt.unyt_array(np.full(N, 1e5), "Msun"),
           "densities": unyt.unyt_array(rng.uniform(0.5, 2.0, N) * rho, "Msun/kpc**3"),
           "smoothing_lengths": unyt.unyt_array(np.full(N, h), "kpc"),
           "internal_energies": unyt.unyt_array(np.full(N, 100.0), "km**2/s**2"),
           "particle_ids": np.arange(N) + 1}
    stars = {"coordinates": unyt.unyt_array(rng.random((200, 3)) * BOX, "kpc"),
             "masses": unyt.unyt_array(np.full(200, 1e5), "Msun"), "particle_ids": np.arange(200) + 100_000}
    if code == "swift":
        path = directory / "snap_0000.hdf5"
        write_swift(path, boxsize=BOX * unyt.kpc, gas=gas, stars=stars, softening=200 * unyt.pc, h_min_ratio=0.1,
                    cells=4, nfiles=2, virtual=True)
        return path
    path = directory / "snapshot_000.hdf5"
    write_gadget4(path, boxsize=BOX * unyt.kpc, gas=gas, stars=stars, softening=200 * unyt.pc, nfiles=2)
    return directory / "snapshot_000.0.hdf5"


@pytest.fixture(scope="module")
def originals(tmp_path_factory):
    out = {}
    for code in ("swift", "gadget"):
        d = tmp_path_factory.mktemp(f"clean_{code}")
        out[code] = _write(d, code)
    return out


def poke(member: int, dataset: str, value, where):
    def mutate(d):
        with h5py.File(sorted(d.glob("*.[0-9].hdf5"))[member], "r+") as fh:
            data = fh[dataset][...]
            data[where] = value
            fh[dataset][...] = data
    return mutate


def cells(dataset: str, change):
    """Change /Cells/<dataset>/PartType0 in every member (the virtual file's copy too)."""
    def mutate(d):
        for f in sorted(d.glob("*.hdf5")):
            with h5py.File(f, "r+") as fh:
                values = fh[f"Cells/{dataset}/PartType0"][...]
                fh[f"Cells/{dataset}/PartType0"][...] = change(values)
    return mutate


def _permute_cells(offsets):
    """Swap the offsets of two cells of member 0 holding gas (the counts stay)."""
    out = offsets.copy()
    out[[0, 1]] = out[[1, 0]]
    return out


def _swap_far_cells(bounds):
    """Exchange the particle bounds of the first and last cells (far apart: their rows lie outside)."""
    out = bounds.copy()
    out[[0, -1]] = out[[-1, 0]]
    return out


def _roll(values):
    return np.roll(values, 1)


CASES = [
    ("swift", "densities_nan_one_member", poke(1, "PartType0/Densities", np.nan, slice(3, 6))),
    ("swift", "densities_all_nan", lambda d: [poke(i, "PartType0/Densities", np.nan, slice(None))(d) for i in (0, 1)]),
    ("swift", "densities_zero", poke(0, "PartType0/Densities", 0.0, 7)),
    ("swift", "densities_negative", poke(1, "PartType0/Densities", -1.0, slice(0, 10))),
    ("swift", "densities_inf", poke(0, "PartType0/Densities", np.inf, 2)),
    ("swift", "smoothing_nan", poke(1, "PartType0/SmoothingLengths", np.nan, 9)),
    ("swift", "smoothing_zero", poke(0, "PartType0/SmoothingLengths", 0.0, 1)),
    ("swift", "masses_negative", poke(1, "PartType0/Masses", -1.0, 4)),
    ("swift", "coordinates_nan", poke(0, "PartType0/Coordinates", np.nan, (5, 1))),
    ("swift", "star_coordinates_nan", poke(1, "PartType4/Coordinates", np.nan, (3, 2))),
    ("swift", "cells_offsets_permuted", cells("OffsetsInFile", _permute_cells)),
    ("swift", "cells_bounds_swapped", lambda d: [cells(k, _swap_far_cells)(d) for k in ("MinPositions", "MaxPositions")]),
    ("swift", "cells_counts_rolled", cells("Counts", _roll)),
    ("swift", "cells_counts_negative", cells("Counts", lambda c: np.where(np.arange(c.size) == 3, -c[3] - 1, c))),
    ("swift", "cells_offsets_out_of_range", cells("OffsetsInFile", lambda o: o + 10_000)),
    ("swift", "cells_files_out_of_range", cells("Files", lambda f: f + 5)),
    ("swift", "cells_bounds_nan", cells("MinPositions", lambda b: np.where(np.arange(b.shape[0])[:, None] == 0, np.nan,
                                                                          b))),
    ("gadget", "g4_densities_nan_second_member", poke(1, "PartType0/Density", np.nan, slice(0, 3))),
    ("gadget", "g4_smoothing_zero", poke(0, "PartType0/SmoothingLength", 0.0, 4)),
    ("gadget", "g4_masses_nan", poke(1, "PartType0/Masses", np.nan, 2)),
]
DASK_CASES = {"densities_nan_one_member", "cells_bounds_swapped", "g4_densities_nan_second_member"}


def _broken(tmp_path, originals, code, mutate):
    src = originals[code]
    d = tmp_path / "in"
    shutil.copytree(src.parent, d)
    mutate(d)
    return d / src.name


def _refusal(path, **kw):
    """(error class name, message) of the audit, or None when it gave a result."""
    try:
        snapcheck.audit(str(path), min_members=20, **kw)
    except SnapcheckError as err:
        return type(err).__name__, str(err)
    return None


WHOLE_BOX = {"centre": unyt.unyt_array([2.0, 2.0, 2.0], "kpc"), "radius": 10 * unyt.kpc}


@pytest.mark.parametrize("code, name, mutate", CASES, ids=[c[1] for c in CASES])
def test_chunked_and_region_refuse_what_memory_refuses(tmp_path, originals, code, name, mutate):
    path = _broken(tmp_path, originals, code, mutate)
    in_memory = _refusal(path)
    assert in_memory is not None, f"{name}: the in-memory audit accepted the broken file"
    cls, message = in_memory
    assert "\n" not in message and ".hdf5" in message
    assert _refusal(path, memory_limit="1GB", min_chunks=8) == in_memory
    assert _refusal(path, region=WHOLE_BOX) == in_memory


def test_clean_files_are_audited_on_every_path(originals):
    for path in originals.values():
        a = snapcheck.audit(str(path), min_members=20).snapshots[0]
        b = snapcheck.audit(str(path), min_members=20, memory_limit="1GB", min_chunks=8).snapshots[0]
        assert a.gas.count == b.gas.count == N
        assert b.summary()["gas"]["mass_Msun"] == pytest.approx(a.summary()["gas"]["mass_Msun"], rel=1e-12)


@pytest.mark.parametrize("code, name, mutate", [c for c in CASES if c[1] in DASK_CASES],
                         ids=[c[1] for c in CASES if c[1] in DASK_CASES])
def test_command_line_refuses_the_same_on_every_path(tmp_path, capsys, originals, code, name, mutate):
    """Exit 2 and the same stderr line in memory, with --memory-limit, --region and --dask local:1."""
    pytest.importorskip("distributed")
    path = _broken(tmp_path, originals, code, mutate)
    lines = set()
    for extra in ([], ["--memory-limit", "4GB"], ["--region", "sphere=2,2,2,10kpc"], ["--dask", "local:1"]):
        status, out, err = run_main(capsys, ["audit", path, "--json", tmp_path / "s.json", "-q", *extra])
        assert status == 2, (extra, status, err)
        err_lines = [line for line in err.strip().splitlines() if line.startswith("snapcheck: error:")]
        assert len(err_lines) == 1, (extra, err)
        lines.add(err_lines[0])
        assert not (tmp_path / "s.json").exists()
    assert len(lines) == 1, lines
