"""Regenerate the figures of ``docs/guide.md`` (``docs/images/audit_*.png``) from the guide's own audits.

The guide walks through two audits of the SWIFT fixtures shipped in ``fixtures/swift/``; this
script runs exactly those two commands (through the Python API, into a temporary directory) and
copies the report figures the guide shows to ``docs/images/`` under stable names, so the pictures
in the docs are the ones the current code draws::

    python tools/make_doc_images.py            # writes docs/images/audit_*.png
    python tools/make_doc_images.py --check    # lists what would be written, writes nothing

It only ever writes the seven PNG files named in ``GUIDE_IMAGES`` below.
"""

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import unyt

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO / "fixtures" / "swift"
IMAGES = REPO / "docs" / "images"

# name in docs/images -> (audit, figure name pattern in the report's figures/ directory)
GUIDE_IMAGES = {
    "audit_large_phase_stored.png": ("coldbox", "*coldbox_hmin_large_0004*phase_stored*.png"),
    "audit_large_phase_recomputed.png": ("coldbox", "*coldbox_hmin_large_0004*phase_recomputed*.png"),
    "audit_large_cumulative.png": ("coldbox", "*coldbox_hmin_large_0004*cumulative*.png"),
    "audit_large_criteria_plane.png": ("coldbox", "*coldbox_hmin_large_0004*criteria_plane*.png"),
    "audit_comparison.png": ("coldbox", "*comparison*.png"),
    "audit_clumps_stars.png": ("clumps", "*clumps_stars_gas_0002*stars*.png"),
    "audit_large_zone_gas.png": ("coldbox", "*coldbox_hmin_large_0004*zone_gas*.png"),
}


def _run_audits(workdir):
    """Run the guide's two audits into ``workdir``; return {audit name: figures directory}."""
    import snapcheck as sc

    coldbox = [FIXTURES / "coldbox_hmin_large_0004.hdf5", FIXTURES / "coldbox_hmin_small_0004.hdf5"]
    result = sc.audit(coldbox)
    result.write_report(workdir / "coldbox")
    clumps = sc.audit(FIXTURES / "clumps_stars_gas_0002.hdf5",
                      linking_length=50 * unyt.pc, min_members=10)
    clumps.write_report(workdir / "clumps")
    return {"coldbox": workdir / "coldbox" / "figures", "clumps": workdir / "clumps" / "figures"}


def _pick(figures_dir, pattern):
    matches = sorted(figures_dir.glob(pattern))
    if len(matches) != 1:
        names = ", ".join(p.name for p in sorted(figures_dir.glob("*.png")))
        raise SystemExit(f"make_doc_images: {len(matches)} figures match {pattern!r} in {figures_dir} "
                         f"(figures there: {names})")
    return matches[0]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="list the figures, write nothing")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        dirs = _run_audits(Path(tmp))
        picked = {name: _pick(dirs[audit], pattern) for name, (audit, pattern) in GUIDE_IMAGES.items()}
        for name, source in picked.items():
            target = IMAGES / name
            print(f"{source.name} -> {target.relative_to(REPO)}")
            if not args.check:
                shutil.copyfile(source, target)
    return 0


if __name__ == "__main__":
    sys.exit(main())
