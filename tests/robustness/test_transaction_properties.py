"""Property tests: whatever two reports are, a death at any moment of the rewrite is repaired to one of them.

And ``--dask`` values: any text gives either a parsed engine spec or one InvalidParameterError line,
never another exception; a scheduler address with a host and a port comes back in canonical form.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from snapcheck_testing.transactions import Death, dying_at, report_state

from snapcheck.errors import InvalidParameterError
from snapcheck.outputs import ReportWriter, repair_report_dir
from snapcheck.scale.engines import parse_dask_spec

NAMES = st.sampled_from(["index.html", "summary.json", "zones.csv", "figures/00_a_stars.png",
                         "figures/01_b_phase.png", "figures/sub/02_c.png", "figures/sub/deeper/03_d.png"])
REPORT = st.dictionaries(NAMES, st.text(alphabet="abc\n", min_size=0, max_size=8), min_size=1, max_size=7)


def _write(directory: Path, files: dict) -> None:
    with ReportWriter(directory) as writer:
        for rel, text in files.items():
            writer.path(rel).write_text(text)


@settings(max_examples=40, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(old=REPORT, new=REPORT, step=st.integers(min_value=1, max_value=60), again=st.integers(0, 3))
def test_a_death_anywhere_is_repaired_to_the_old_or_the_new_report(monkeypatch, old, new, step, again):
    root = Path(tempfile.mkdtemp())
    try:
        _write(root / "old", old)
        shutil.copytree(root / "old", root / "new")
        _write(root / "new", new)
        states = (report_state(root / "old"), report_state(root / "new"))
        d = root / "d"
        shutil.copytree(root / "old", d)
        with monkeypatch.context() as m:
            dying_at(m, step)
            try:
                _write(d, new)
            except Death:
                pass
        if again:  # and a second death inside the repair
            with monkeypatch.context() as m:
                dying_at(m, again)
                try:
                    repair_report_dir(d)
                except Death:
                    pass
        repair_report_dir(d)
        assert report_state(d) in states
    finally:
        shutil.rmtree(root, ignore_errors=True)


@given(st.text(max_size=40))
def test_any_dask_text_is_parsed_or_refused_in_one_line(text):
    try:
        kind, value = parse_dask_spec(text)
    except InvalidParameterError as exc:
        assert str(exc).startswith("dask = ") and len(str(exc).splitlines()) == 1
        return
    assert kind in ("local", "address")
    if kind == "local":
        assert 1 <= value <= 4096
    else:
        scheme, _, rest = value.partition("://")
        assert scheme in ("tcp", "tls", "ws", "wss") and 1 <= int(rest.rpartition(":")[2]) <= 65535


@given(scheme=st.sampled_from(["", "tcp://", "tls://", "TCP://"]),
       host=st.from_regex(r"[a-z][a-z0-9-]{0,10}(\.[a-z0-9]{1,5}){0,2}", fullmatch=True),
       port=st.integers(1, 65535))
def test_a_scheduler_address_comes_back_canonical(scheme, host, port):
    kind, value = parse_dask_spec(f"{scheme}{host}:{port}")
    assert kind == "address" and value == f"{(scheme[:-3] or 'tcp').lower()}://{host}:{port}"


@given(host=st.from_regex(r"[a-z][a-z0-9]{0,10}", fullmatch=True))
def test_a_scheduler_address_without_a_port_names_the_fix(host):
    try:
        parse_dask_spec(f"tcp://{host}")
    except InvalidParameterError as exc:
        assert f"needs a port, e.g. tcp://{host}:8786" in str(exc)
    else:
        raise AssertionError("an address without a port was accepted")
