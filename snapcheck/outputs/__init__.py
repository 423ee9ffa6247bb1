"""Where snapcheck may write, and writing there without ever leaving a half-written state.

One rule for every command that writes (``audit -o/--json``, ``info --json``, ``criteria
--json/--plot``, ``synth OUT``, ``demo -o``): **outputs are owned**.

* A report directory is written only if it is new, empty, or a previous snapcheck report,
  recognised by the manifest :data:`MANIFEST` that snapcheck writes there (the files it wrote and
  the snapcheck version). Only the files snapcheck wrote are replaced or removed; anything else in
  the directory (``figures/my_plot.png``) is left alone.
* A single output file (``--json FILE``, ``--plot FILE``, ``synth OUT``) replaces an existing file
  only if that file is a snapcheck output of the same kind (a summary JSON recognised by its keys,
  a snapshot written by :mod:`snapcheck.io.write`, recognised by an attribute in its header).
* ``force=True`` (the commands' ``--force``) lifts these two rules, and nothing else: an input of
  the same command (compared by resolved path and :func:`os.path.samefile`, every member of a
  multi-file set included) is never overwritten, a directory is never replaced by a file (nor a
  file by a directory), and devices are never replaced.
* Every location is checked (parent exists and is writable, name length, not a directory where a
  file is expected, symlinked ``figures/``...) by :func:`check_file` / :func:`check_report_dir`
  **before** any work starts; the problem is raised as one
  :class:`~snapcheck.errors.InvalidParameterError` line naming the option and the path.
* Writes are atomic: a file is written to a temporary sibling and moved in with
  :func:`os.replace`; a report is written to a temporary directory and moved in file by file, the
  replaced files kept aside until the end, so that a failure, Ctrl-C, SIGTERM or SIGHUP rolls
  back to the previous state, and a journal lets the next run repair what a ``kill -9`` left
  half done (:mod:`.transaction`).
* A write that fails (a full disk) is one :class:`~snapcheck.errors.OutputWriteError` line naming
  the option and the path the user gave, and leaves nothing behind.

Modules: :mod:`.recognise` (inputs, snapcheck's own outputs, the manifest), :mod:`.locations`
(the checks before any work), :mod:`.atomic` (one file), :mod:`.transaction` (a directory),
:mod:`.checkpoints` (a chunked audit's checkpoint and per-particle directories).

Examples
--------
>>> import json, tempfile
>>> from pathlib import Path
>>> from snapcheck.outputs import check_file, check_report_dir, json_kind
>>> d = Path(tempfile.mkdtemp())
>>> mine = d / "notes.json"
>>> _ = mine.write_text('{"mine": 1}')
>>> check_file(mine, option="--json", kind="criteria")
Traceback (most recent call last):
...
snapcheck.errors.InvalidParameterError: --json = '...notes.json': exists and is not a criteria JSON written by snapcheck; choose another file or pass --force to replace it
>>> ours = d / "c.json"
>>> _ = ours.write_text(json.dumps({"snapcheck_output": "criteria", "snapcheck_version": "0.1.0"}))
>>> json_kind(ours), check_file(ours, option="--json", kind="criteria").name
('criteria', 'c.json')
>>> check_report_dir(d, option="-o")
Traceback (most recent call last):
...
snapcheck.errors.InvalidParameterError: -o = '...': exists, is not empty and is not a snapcheck report (no .snapcheck-report.json); choose a new directory or pass --force to write into it (nothing of yours is deleted)
"""

from ..io.write import is_snapcheck_snapshot
from .atomic import ChildWriteError, atomic_write, free_bytes, run_isolated
from .checkpoints import checkpoint_dir, clear_checkpoints, remove_checkpoint_dir
from .locations import check_file, check_free_space, check_json_beside_report, check_report_dir
from .recognise import (
    CHECKPOINTS,
    FIGURE_MARK,
    MANIFEST,
    PARTICLES,
    figure_metadata,
    input_files,
    is_checkpoint_dir,
    is_snapcheck_figure,
    json_kind,
    read_manifest,
    same_file,
)
from .transaction import ReportWriter, repair_report_dir

__all__ = [
    "CHECKPOINTS",
    "FIGURE_MARK",
    "MANIFEST",
    "PARTICLES",
    "ChildWriteError",
    "ReportWriter",
    "atomic_write",
    "check_file",
    "check_free_space",
    "check_json_beside_report",
    "check_report_dir",
    "checkpoint_dir",
    "clear_checkpoints",
    "figure_metadata",
    "free_bytes",
    "input_files",
    "is_checkpoint_dir",
    "is_snapcheck_figure",
    "is_snapcheck_snapshot",
    "json_kind",
    "read_manifest",
    "remove_checkpoint_dir",
    "repair_report_dir",
    "run_isolated",
    "same_file",
]
