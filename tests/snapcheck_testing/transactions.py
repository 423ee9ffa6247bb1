"""A report directory's state, and a process that dies at any file operation of a report rewrite (simulated)."""

from __future__ import annotations

import json
import os
from pathlib import Path

from snapcheck.outputs import MANIFEST, ReportWriter

from .files import tree_state


def report_state(directory) -> dict:
    """:func:`tree_state`, with the report manifest compared by content less its transaction id."""
    state = tree_state(directory)
    manifest = Path(directory) / MANIFEST
    if manifest.is_file():
        data = json.loads(manifest.read_text())
        data.pop("transaction", None)
        state[MANIFEST] = json.dumps(data, sort_keys=True)
    return state


class Death(BaseException):
    """The process dies here (kill -9): no rollback, no cleanup."""


def dying_at(monkeypatch, step):
    """Make the ``step``-th file operation of a transaction kill it (in this process, simulated)."""
    count = [0]
    real = {name: getattr(os, name) for name in ("replace", "unlink", "rmdir", "mkdir")}

    def counted(name):
        def op(*args, **kwargs):
            count[0] += 1
            if count[0] == step:
                raise Death
            return real[name](*args, **kwargs)
        return op

    for name in real:
        monkeypatch.setattr(os, name, counted(name))
    exit_ = ReportWriter.__exit__

    def dying_exit(self, exc_type, exc, tb):
        if exc_type is Death:  # the kernel closes a killed process's files, which releases the journal's lock
            if self._journal is not None:
                self._journal.close()
            return False
        return exit_(self, exc_type, exc, tb)

    monkeypatch.setattr(ReportWriter, "__exit__", dying_exit)
    return count
