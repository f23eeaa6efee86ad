"""Run the ``formation-env`` command in-process for tests: exit code and captured output."""

from __future__ import annotations

import contextlib
import io

from formation_env.cli import main


def run_main(*argv: str) -> tuple[int, str, str]:
    """``formation-env ARGV...`` in this process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()
