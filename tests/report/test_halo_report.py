"""The report of a cosmological run: the haloes, the mode and the run against redshift on the page and in figures."""

from __future__ import annotations

import re

import pytest

import snapcheck
from snapcheck.report import write_report


@pytest.fixture(scope="module")
def cosmo_report(fixtures_dir, tmp_path_factory):
    result = snapcheck.audit(fixtures_dir / "swift_cosmo", quick=True)
    out = tmp_path_factory.mktemp("cosmo_report") / "report"
    write_report(result, out)
    page = re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "IMG", (out / "index.html").read_text())
    return result, out, re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", page))


@pytest.mark.slow
def test_report_shows_the_most_affected_haloes_and_the_run_against_redshift(cosmo_report):
    result, out, text = cosmo_report
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert "01_snap_0003_haloes.png" in figures and "series_redshift_0.png" in figures
    assert "The run across redshift" in text
    assert "the softening switches from comoving to maximal physical at z = 4" in text
    assert "Box mode : a cosmological run (z = 2.5, a = 0.2857)" in text
    top = text[text.index("The 10 haloes with most runaway-zone gas"):]
    assert top.split("clumps", 1)[1].split()[:5] == ["8", "1.04e12", "1.77e11", "8.70e10", "8.70e10"]  # halo 8 first
    assert "the rows add up to the snapshot's 1.40e11 Msun" in text
    assert "no galaxy centre (box mode: the clumps are located in the haloes)" in text
    assert " None " not in text and "outside the inner 3 kpc" not in text
    assert (out / "haloes.csv").is_file() and (out / "series.csv").is_file()


@pytest.mark.slow
def test_figure_titles_and_tables_say_z(cosmo_report):
    result, _, text = cosmo_report
    figs = result.figures
    assert figs["1_phase_recomputed"].axes[0].get_title().startswith("snap_0003.hdf5, z = 2.5")
    assert figs["1_haloes"].axes[0].get_title() == "snap_0003.hdf5, z = 2.5: 19 groups (SWIFT FoF)"
    assert "19 groups at z = 2.5 (a = 0.2857), t = 2628 Myr" in text
