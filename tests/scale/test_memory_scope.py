"""What ``memory_limit`` bounds: the audit's own memory in a user's process, the whole process on the command line.

The suite must not depend on how much memory the test process holds when these run (pytest holds
1.2 GB after compiling snapcheck's kernels): the API's limit counts what the audit adds, and the
command line's runs in a process of its own.
"""

import json
import re

import numpy as np
import pytest
from snapcheck_testing import run_cli

import snapcheck
from snapcheck.errors import InvalidParameterError
from snapcheck.scale import plan_chunks
from snapcheck.scale.memory import process_memory
from snapcheck.units import parse_memory


def _resident() -> int:
    return process_memory()[0]


def test_plan_budget_is_the_limit_whatever_the_process_holds(swift_multi):
    """The budget of a plan made in a process holding an extra 1.6 GB is the same as without it."""
    before = plan_chunks(swift_multi, "1GB", bytes_per_particle=300, linking_length=25.0)
    ballast = np.ones(200_000_000)  # 1.6 GB, touched: resident
    try:
        assert _resident() > 1.6e9
        after = plan_chunks(swift_multi, "1GB", bytes_per_particle=300, linking_length=25.0)
    finally:
        del ballast
    # the limit less the cell table every process running chunks holds (and the smoothing lengths held
    # for them), not less the process's memory
    assert before.chunk_budget == after.chunk_budget == 1_000_000_000 - before.table_bytes - before.h_held_bytes
    assert before.h_held_bytes == after.h_held_bytes == 8 * 200_000
    assert 0 < before.table_bytes == after.table_bytes < 1e6
    assert [c.cells.tolist() for c in before.chunks] == [c.cells.tolist() for c in after.chunks]


def test_audit_in_a_large_process_is_not_refused(swift_multi):
    """A notebook holding 1.6 GB asks for a 1 GB audit: it runs, with the numbers of a small process's."""
    small = snapcheck.audit(str(swift_multi), memory_limit="1GB", min_chunks=4, min_members=20)
    ballast = np.ones(200_000_000)
    try:
        large = snapcheck.audit(str(swift_multi), memory_limit="1GB", min_chunks=4, min_members=20)
    finally:
        del ballast
    a, b = small.snapshots[0], large.snapshots[0]
    assert b.engine["engine"] == "serial" and b.engine["memory_limit_bytes"] == a.engine["memory_limit_bytes"]
    assert b.engine["chunks"] == a.engine["chunks"] >= 4
    assert b.gas.zone_mass_Msun("recomputed") == a.gas.zone_mass_Msun("recomputed")
    assert b.gas.count == a.gas.count


def test_process_scope_counts_this_process(swift_multi):
    """``memory_scope="process"`` (what the command line uses): a limit below this process's own memory is refused."""
    held = _resident()
    with pytest.raises(InvalidParameterError) as err:
        snapcheck.audit(str(swift_multi), memory_limit=int(held * 0.5), memory_scope="process")
    message = str(err.value)
    assert "the process's own" in message and "smallest limit that works is" in message
    smallest = parse_memory(re.search(r"smallest limit that works is (\S+)", message).group(1))
    assert smallest > held


def test_unknown_scope_is_refused(swift_multi):
    with pytest.raises(InvalidParameterError, match="memory_scope"):
        snapcheck.audit(str(swift_multi), memory_limit="1GB", memory_scope="machine")


@pytest.mark.parametrize("value", ["inf", "infGB", "1e400", "nan", float("inf"), float("nan"), "-1GB", 0, True])
def test_memory_limits_that_are_not_amounts(value):
    with pytest.raises(InvalidParameterError, match="memory_limit"):
        parse_memory(value)


@pytest.mark.slow
def test_cli_refuses_a_limit_below_its_process_and_names_the_smallest_that_works(swift_multi, tmp_path):
    """``--memory-limit 100MB`` is refused before any work with the smallest value; that value audits."""
    out = tmp_path / "summary.json"
    cmd = ["audit", swift_multi, "--json", out, "-q", "--min-members", "20"]
    low = run_cli(cmd + ["--memory-limit", "100MB"])
    assert low.returncode == 2 and not out.exists()
    lines = low.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("snapcheck: error:"), low.stderr
    smallest = re.search(r"smallest limit that works is (\S+)", lines[0]).group(1)
    assert parse_memory(smallest) > 100e6
    ok = run_cli(cmd + ["--memory-limit", smallest])
    assert ok.returncode == 0, ok.stderr
    engine = json.loads(out.read_text())["snapshots"][0]["engine"]
    assert engine["engine"] == "serial" and engine["memory_limit_bytes"] == parse_memory(smallest)
