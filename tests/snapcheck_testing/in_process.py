"""``snapcheck.cli.main`` in the test process, with a stand-in audit, and the one-error-line check."""

from __future__ import annotations

import numpy as np

from snapcheck.cli import main


class ReachedWork(BaseException):
    """Raised by the stand-in audit: every check passed and the work would start now."""


def audit_probe(snaps, **kwargs):
    """Stand-in for :func:`snapcheck.pipeline.audit`: read what the audit reads first, then stop.

    Reading the gas arrays gives the reader the chance to reject bad values where they are used.
    """
    for snap in snaps:
        gas = snap.gas
        for name in ("coordinates", "masses", "densities", "smoothing_lengths"):
            np.asarray(getattr(gas, name))
    raise ReachedWork()


def run_main(capsys, argv, *, probe=None):
    """Run ``snapcheck argv`` in-process; return (status, stdout, stderr).

    ``status`` is the exit status, ``"work"`` if the stand-in audit was reached (with ``probe``,
    a monkeypatch fixture), or the SystemExit code of a usage error.
    """
    if probe is not None:
        probe.setattr("snapcheck.pipeline.audit", audit_probe)
    try:
        status = main([str(a) for a in argv])
    except ReachedWork:
        status = "work"
    except SystemExit as exc:
        status = exc.code
    out, err = capsys.readouterr()
    return status, out, err


def assert_one_error_line(err: str, *, names=(), code_line="snapcheck"):
    """stderr is exactly one line, no traceback, and (for input problems) names one of ``names``."""
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(code_line), lines[0]
    if names:
        assert any(str(n) in lines[0] for n in names), (lines[0], names)
    return lines[0]
