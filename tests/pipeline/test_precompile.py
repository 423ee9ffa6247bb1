"""Compiling the kernel families ahead, on several processes, leaves nothing for the audit to compile."""

import json
import os
import subprocess
import sys
import textwrap

from hypothesis import given
from hypothesis import strategies as st

from snapcheck.kernel_families import FAMILY_MODULES, FAMILY_SECONDS, families_for, modules_of
from snapcheck.pipeline.precompile import split

FAMILIES = tuple(FAMILY_MODULES)


@given(st.sets(st.sampled_from(FAMILIES), min_size=1), st.integers(1, 8))
def test_split_puts_every_family_in_one_group_and_this_process_takes_the_longest(families, processes):
    groups = split(sorted(families), processes)
    flat = [f for g in groups for f in g]
    assert sorted(flat) == sorted(families)
    assert len(groups) == min(processes, len(families))
    loads = [sum(FAMILY_SECONDS[f] for f in g) for g in groups]
    assert loads[0] == max(loads)
    # greedy longest-first: no group exceeds the best possible by more than the longest family
    assert max(loads) <= sum(loads) / len(groups) + max(FAMILY_SECONDS[f] for f in families)


def test_families_of_an_audit():
    assert families_for(stars=False, chunked=False) == ("solve", "tree", "exact")
    assert set(modules_of(families_for(stars=True, chunked=True))) == {m for v in FAMILY_MODULES.values() for m in v}


def test_after_precompile_an_audit_compiles_nothing(tmp_path, fixture_file):
    # the exercisers must call every kernel with the argument types the audits use: in memory and
    # chunked, on a snapshot with stars (FoF); any kernel left over would be compiled (and listed) here
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    ahead = "from snapcheck.pipeline.precompile import precompile; precompile(%r, 2)" % (families_for(True, True),)
    subprocess.run([sys.executable, "-c", ahead], env=env, check=True, timeout=600)
    path = fixture_file("swift/clumps_stars_gas_0002.hdf5")
    audit = textwrap.dedent(f"""
        import json
        from numba.core import event
        import snapcheck as sc
        compiled = []
        class Listener(event.Listener):
            def on_start(self, ev):
                fn = getattr(ev.data.get("dispatcher"), "py_func", None)
                compiled.append(f"{{fn.__module__}}.{{fn.__qualname__}}" if fn else "?")
            def on_end(self, ev):
                pass
        event.register("numba:compile", Listener())
        memory = sc.audit(sc.open({str(path)!r}))
        chunked = sc.audit(sc.open({str(path)!r}), memory_limit="2GB", min_chunks=8)
        one = [r.summary["snapshots"][0] for r in (memory, chunked)]
        print(json.dumps({{"compiled": compiled, "chunks": one[1]["engine"]["chunks"],
                          "zones": [s["zones"] for s in one], "clumps": [s["clumps"]["count"] for s in one]}}))
    """)
    out = subprocess.run([sys.executable, "-c", audit], env=env, capture_output=True, text=True, check=True,
                         timeout=600)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["compiled"] == []
    assert got["chunks"] >= 8  # the chunked path (the ghost filter) ran
    assert got["zones"][0] == got["zones"][1] and got["clumps"][0] == got["clumps"][1] > 0
