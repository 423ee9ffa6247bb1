"""The audit as a pipeline: options in, a runner per snapshot, one finish, results out.

:func:`audit` (also ``snapcheck.audit``), :func:`open_all`, :func:`finish`; the results
:class:`AuditResult` and :class:`SnapshotAudit`; the runners :func:`run_in_memory` (here) and
:func:`snapcheck.scale.runner.run_chunked`; the options :class:`snapcheck.options.AuditOptions`;
what an audit says while it runs, :mod:`snapcheck.pipeline.progress` (:class:`Progress`,
:class:`LogProgress`, :class:`TerminalProgress`).
"""

from ..options import AuditOptions
from ..stages.series import same_resolution
from .audit import STAGES, Clock, audit, finish, open_all
from .in_memory import run_in_memory
from .progress import LogProgress, Progress, TerminalProgress
from .result import AuditResult, SnapshotAudit

__all__ = ["audit", "open_all", "finish", "run_in_memory", "AuditResult", "SnapshotAudit", "AuditOptions", "Clock",
           "STAGES", "same_resolution", "Progress", "LogProgress", "TerminalProgress"]
