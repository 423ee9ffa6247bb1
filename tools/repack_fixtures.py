"""Copy the real SWIFT / Gadget-4 outputs into ``fixtures/``, rewriting HDF5 files losslessly.

Every dataset of an HDF5 file is rewritten chunked with the shuffle filter and gzip level 9;
groups, dataset dtypes and shapes, every attribute (name, dtype, shape, value), and soft and
external links (as links) are kept.
A file is kept byte for byte when the rewrite is not smaller. Files holding virtual datasets (SWIFT's virtual snapshot files, which point at their member files
by name) and non-HDF5 files (READMEs, parameter files) are copied byte for byte.
``fixtures/MANIFEST.json`` records, for every source file, a digest of its HDF5 content (groups,
datasets, attributes, links: names, dtypes, shapes, values, link targets; not storage) or of its
bytes;
``tests/test_fixture_files.py`` recomputes it on the files in ``fixtures/``, which proves the
rewrite changed nothing.

Usage::

    python tools/repack_fixtures.py SOURCE_DIR fixtures/

Existing files in the destination are left alone unless ``--force`` is given.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
from pathlib import Path

import h5py
import numpy as np

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def is_hdf5(path: Path) -> bool:
    with open(path, "rb") as f:
        return f.read(8) == HDF5_SIGNATURE


def has_virtual_datasets(path: Path) -> bool:
    found = []

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset) and obj.is_virtual:
            found.append(name)

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return bool(found)


def _value_bytes(value) -> bytes:
    array = np.asarray(value)
    if array.dtype.kind == "O":  # variable-length strings or references: compare their text
        return repr(array.tolist()).encode()
    return np.ascontiguousarray(array).tobytes()


def _attribute_records(obj):
    for name in sorted(obj.attrs):
        attr_id = h5py.h5a.open(obj.id, name.encode())
        yield f"@{name}|{attr_id.dtype.str}|{attr_id.shape}".encode(), _value_bytes(obj.attrs[name])


def content_digest(path: Path) -> str:
    """sha256 over every group, dataset (dtype, shape, values), attribute and link of an HDF5 file.

    Soft and external links (SWIFT's ``GasParticles`` -> ``/PartType0`` aliases) enter as their
    targets, so a copy that turned a link into a second copy of the group has another digest.
    Storage details (chunking, filters, layout on disk) do not enter, so a lossless rewrite has
    the digest of its original.
    """
    digest = hashlib.sha256()
    with h5py.File(path, "r") as f:
        for head, body in _attribute_records(f):
            digest.update(head + body)
        records = []

        def walk(group, prefix):
            for name in sorted(group):
                full = f"{prefix}{name}"
                link = group.get(name, getlink=True)
                if isinstance(link, h5py.SoftLink):
                    records.append((full, f"S{full}->{link.path}".encode(), None))
                elif isinstance(link, h5py.ExternalLink):
                    records.append((full, f"E{full}->{link.filename}:{link.path}".encode(), None))
                else:
                    obj = group[name]
                    records.append((full, None, obj))
                    if isinstance(obj, h5py.Group):
                        walk(obj, f"{full}/")

        walk(f, "")
        for full, text, obj in sorted(records, key=lambda r: r[0]):
            if text is not None:
                digest.update(text)
            elif isinstance(obj, h5py.Dataset):
                digest.update(f"D{full}|{obj.dtype.str}|{obj.shape}".encode())
                digest.update(_value_bytes(obj[()]))
                for head, body in _attribute_records(obj):
                    digest.update(head + body)
            else:
                digest.update(f"G{full}".encode())
                for head, body in _attribute_records(obj):
                    digest.update(head + body)
    return digest.hexdigest()


def copy_attributes(src, dst) -> None:
    for name in src.attrs:
        attr_id = h5py.h5a.open(src.id, name.encode())
        value = src.attrs[name]
        dst.attrs.create(name, data=np.asarray(value).reshape(attr_id.shape), dtype=attr_id.dtype)


def copy_group(src: h5py.Group, dst: h5py.Group) -> None:
    copy_attributes(src, dst)
    for name in src:
        link = src.get(name, getlink=True)
        if isinstance(link, (h5py.SoftLink, h5py.ExternalLink)):
            dst[name] = link  # keep the link itself, not a second copy of its target
            continue
        obj = src[name]
        if isinstance(obj, h5py.Group):
            copy_group(obj, dst.create_group(name))
        elif isinstance(obj, h5py.Dataset):
            if obj.shape and obj.size > 0:
                new = dst.create_dataset(
                    name, data=obj[()], dtype=obj.dtype, chunks=True,
                    compression="gzip", compression_opts=9, shuffle=True,
                )
            else:
                new = dst.create_dataset(name, data=obj[()], dtype=obj.dtype, shape=obj.shape)
            copy_attributes(obj, new)


def repack(src: Path, dst: Path) -> None:
    with h5py.File(src, "r") as fin, h5py.File(dst, "w") as fout:
        copy_group(fin, fout)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path)
    parser.add_argument("dest", type=Path)
    parser.add_argument("--force", action="store_true", help="replace existing destination files")
    args = parser.parse_args(argv)
    manifest_path = args.dest / "MANIFEST.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.exists() else {}
    for path in sorted(p for p in args.source.rglob("*") if p.is_file()):
        target = args.dest / path.relative_to(args.source)
        if target.exists() and not args.force:
            print(f"kept {target} (exists)")
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        if path.name == "README.md":
            continue  # each fixture directory has its own README, written for this project
        how = "copied"
        if is_hdf5(path) and not has_virtual_datasets(path):
            repacked = target.with_name(target.name + ".repack")
            repack(path, repacked)
            if repacked.stat().st_size < path.stat().st_size:
                repacked.replace(target)
                how = "repacked"
            else:  # already compact (SWIFT writes compressed chunks): keep the original bytes
                repacked.unlink()
        if how == "copied":
            shutil.copyfile(path, target)
        relative = str(path.relative_to(args.source))
        if is_hdf5(path):
            manifest[relative] = {"hdf5_content_sha256": content_digest(path)}
        else:
            manifest[relative] = {"file_sha256": hashlib.sha256(path.read_bytes()).hexdigest()}
        print(f"{how} {target}: {path.stat().st_size} -> {target.stat().st_size} bytes")
    manifest_path.write_text(json.dumps(dict(sorted(manifest.items())), indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
