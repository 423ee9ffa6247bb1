"""Hypothesis: corrupt random attributes and datasets of a small snapshot; the CLI never crashes.

Any outcome is allowed (exit 0 with a result, the audit reaching its work, or exit 2 with one line
naming the file), but never a traceback or an internal error, never a changed input, never a stray
file.
"""

from __future__ import annotations

import hashlib
import shutil
import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from snapcheck_testing.files import tree_state, write_tiny
from snapcheck_testing.in_process import assert_one_error_line, run_main


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    """The small snapshot and every attribute and dataset in it."""
    path = write_tiny(tmp_path_factory.mktemp("fuzz") / "tiny.hdf5", n=200)
    attrs, datasets = [], []
    with h5py.File(path, "r") as fh:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                datasets.append(name)
            for key in obj.attrs:
                attrs.append((name, key))
        for key in fh.attrs:
            attrs.append(("/", key))
        fh.visititems(visit)
    return path, sorted(attrs), sorted(datasets)


ATTR_VALUES = [np.bytes_(b"junk"), np.array([np.nan]), np.array([0.0]), np.array([-1.0]), np.array([1e308]),
               np.array([], dtype=float), np.array([1.0, 2.0]), np.int64(-7), np.array([np.inf, 1.0, 1.0])]
DATASET_DAMAGE = ["delete", "nan", "inf", "zero", "negative", "truncate", "int", "string", "flatten", "empty"]


def corrupt_attribute(fh, group, key, value):
    if value is None:
        del fh[group].attrs[key]
    else:
        fh[group].attrs[key] = value


def corrupt_dataset(fh, name, how, index):
    ds = fh[name]
    data = ds[...]
    if how == "delete":
        del fh[name]
        return
    if how in ("nan", "inf", "zero", "negative", "int") and data.dtype.kind not in "fiu":
        return  # PartTypeNames and other strings: only deleted, truncated, flattened or emptied
    if how in ("nan", "inf", "zero", "negative"):
        if data.dtype.kind != "f" or data.size == 0:
            data = data.astype(float)
        flat = data.reshape(-1)
        if flat.size:
            flat[index % flat.size] = {"nan": np.nan, "inf": np.inf, "zero": 0.0, "negative": -abs(flat[0]) - 1}[how]
        new = flat.reshape(data.shape)
    elif how == "truncate":
        new = data[: max(0, len(data) // 2)] if data.ndim else data
    elif how == "int":
        new = np.nan_to_num(np.asarray(data, dtype=float), posinf=0.0, neginf=0.0).astype(np.int64)
    elif how == "string":
        new = np.asarray(data).astype("S12")
    elif how == "flatten":
        new = np.asarray(data).reshape(-1)
    else:  # empty
        new = np.zeros((0,) + data.shape[1:], dtype=data.dtype) if data.ndim else data
    attrs = dict(ds.attrs)
    del fh[name]
    out = fh.create_dataset(name, data=new)
    for k, v in attrs.items():
        out.attrs[k] = v


corruption = st.one_of(
    st.tuples(st.just("attr"), st.integers(0, 10**6), st.sampled_from([*range(len(ATTR_VALUES)), None])),
    st.tuples(st.just("dataset"), st.integers(0, 10**6), st.tuples(st.sampled_from(DATASET_DAMAGE),
                                                                     st.integers(0, 10**6))),
)


@pytest.mark.slow
# hypothesis' failure report imports mypy_extensions, which warns (an error under this suite's filterwarnings)
@pytest.mark.filterwarnings("ignore:mypy_extensions.TypedDict is deprecated:DeprecationWarning")
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(corruptions=st.lists(corruption, min_size=1, max_size=3))
def test_random_corruption_never_crashes_the_cli(pristine, capsys, monkeypatch, corruptions):
    source, attrs, datasets = pristine
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        path = tmp / "fuzzed.hdf5"
        shutil.copyfile(source, path)
        with h5py.File(path, "r+") as fh:
            for kind, pick, arg in corruptions:
                if kind == "attr":
                    group, key = attrs[pick % len(attrs)]
                    if group in fh and key in fh[group].attrs:
                        corrupt_attribute(fh, group, key, None if arg is None else ATTR_VALUES[arg])
                else:
                    name = datasets[pick % len(datasets)]
                    if name in fh:
                        with np.errstate(all="ignore"):
                            corrupt_dataset(fh, name, *arg)
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        before = tree_state(tmp)
        for argv, output in ((["info", path, "--json", tmp / "i.json"], tmp / "i.json"),
                             (["audit", path, "-o", tmp / "rep", "-q"], None)):
            status, _out, err = run_main(capsys, argv, probe=monkeypatch)
            assert status in (0, 2, "work"), (status, err, corruptions)
            if status == 2:
                assert_one_error_line(err, names=("fuzzed.hdf5",))
            else:
                assert "Traceback" not in err and "internal error" not in err
            assert hashlib.sha256(path.read_bytes()).hexdigest() == digest
            after = tree_state(tmp)
            if status == 0 and output is not None:
                after.pop(output.name, None)
            assert after == before, (argv, corruptions)
            if output is not None and output.exists():
                output.unlink()


def test_the_uncorrupted_snapshot_passes_every_command(pristine, capsys, monkeypatch):
    """The control for the fuzz test: the small file itself is read and would be audited."""
    source, attrs, datasets = pristine
    assert len(attrs) > 50 and "PartType0/Coordinates" in datasets
    assert run_main(capsys, ["info", source])[0] == 0
    assert run_main(capsys, ["audit", source, "-q", "--json", "-"], probe=monkeypatch)[0] == "work"
