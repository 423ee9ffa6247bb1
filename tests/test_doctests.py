"""Run the docstring examples of every snapcheck module (they carry the paper's numbers).

Every module must run at least one example, except the modules listed in ``WITHOUT_EXAMPLES``
(package ``__init__`` files that only re-export, numba kernels, the command-line modules, which
tests/cli/test_*_cli.py run through ``snapcheck.cli.main``, and the report writers, which
tests/report/test_report_writers.py checks on drawn reports). The list is checked both ways: a listed
module that gains examples, or no longer exists, fails too, so the list cannot go stale.
"""

import doctest
import importlib
import pkgutil

import pytest

import snapcheck

WITHOUT_EXAMPLES = {
    "snapcheck", "snapcheck.clumps", "snapcheck.criteria", "snapcheck.report",
    "snapcheck.sph", "snapcheck.synth",
    "snapcheck.cli", "snapcheck.cli._common", "snapcheck.cli.audit", "snapcheck.cli.criteria",
    "snapcheck.cli.demo", "snapcheck.cli.info", "snapcheck.cli.notices", "snapcheck.cli.synth",
    "snapcheck.clumps._fof_core", "snapcheck.sph._kernel_core", "snapcheck.sph._kernel_sum",
    "snapcheck.sph._reference", "snapcheck.sph._solve", "snapcheck.sph._tree",
    "snapcheck.io.cells", "snapcheck.io.detect", "snapcheck.io.gadget", "snapcheck.io.snapshot",
    # the audit's stages and their orchestrator: tests/stages and tests/pipeline run them on real files
    "snapcheck.pipeline", "snapcheck.pipeline.audit", "snapcheck.pipeline.in_memory", "snapcheck.pipeline.result",
    "snapcheck.stages", "snapcheck.stages.density", "snapcheck.stages.figure_data",
    "snapcheck.stages.gas", "snapcheck.stages.partials", "snapcheck.stages.read", "snapcheck.stages.recommend",
    "snapcheck.stages.result",
    # chunk machinery: every example needs a multi-file snapshot on disk; tests/scale writes and runs them
    "snapcheck.scale", "snapcheck.scale.density", "snapcheck.scale.fof",
    "snapcheck.scale.ghosts", "snapcheck.scale.cells",
    "snapcheck.scale.runner", "snapcheck.scale.stars", "snapcheck.scale.checkpoint", "snapcheck.scale.particles",
    "snapcheck.io.write_particles",
    "snapcheck.report.csv", "snapcheck.report.figures", "snapcheck.report.html", "snapcheck.report.haloes",
    "snapcheck.report.json_summary",
    "snapcheck.synth.hydro", "snapcheck.synth.setups",
}


def _modules():
    names = ["snapcheck"]
    names += [info.name for info in pkgutil.walk_packages(snapcheck.__path__, prefix="snapcheck.")]
    return names


MODULES = _modules()


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} docstring example(s) failed in {name}"
    if name in WITHOUT_EXAMPLES:
        assert result.attempted == 0, f"{name} now has examples: remove it from WITHOUT_EXAMPLES"
    else:
        assert result.attempted > 0, f"{name} has no docstring example (add one, or list it in WITHOUT_EXAMPLES)"


def test_every_module_listed_without_examples_exists():
    assert WITHOUT_EXAMPLES <= set(MODULES), sorted(WITHOUT_EXAMPLES - set(MODULES))
