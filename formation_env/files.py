"""Atomic file writing shared by the renderer, the grid bench, the CLI and the reports.

A result file is written to a hidden temporary file beside its target and renamed onto it only when
the writer finished, so a failure never leaves a half-written file behind.
"""

from __future__ import annotations

import contextlib
import os
import re
import uuid
from collections.abc import Iterator
from pathlib import Path

TMP_MARK = ".tmp-"  # part of every temporary name (stale-temp clean-up looks for it)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success it is renamed onto ``path``, else removed.

    The temporary name starts with a dot and keeps the suffix (``.name.tmp-<id>.csv``), so format
    sniffing by suffix still works and :func:`formation_env.bench.load_bench` never mistakes it for a result.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}{TMP_MARK}{os.getpid()}-{uuid.uuid4().hex[:8]}{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


_TMP_PID = re.compile(re.escape(TMP_MARK) + r"(\d+)-[0-9a-f]+")


def temp_owner(path: str | Path) -> int | None:
    """Process id that wrote the temporary file ``path`` (from its name), or ``None`` if it is not one."""
    name = Path(path).name
    m = _TMP_PID.search(name)
    return int(m.group(1)) if name.startswith(".") and m else None


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` exists on this machine (signal 0 probes it without touching it)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # exists but belongs to someone else (or cannot be probed): keep its files
    return True


def remove_stale_temps(folder: str | Path) -> list[Path]:
    """Remove temporary files in ``folder`` left by writers that are gone; returns the removed paths.

    A temporary file whose writing process still runs (another bench writing into the same folder,
    or this process) is kept.
    """
    folder = Path(folder)
    removed: list[Path] = []
    if not folder.is_dir():
        return removed
    for p in folder.iterdir():
        pid = temp_owner(p)
        if pid is None or pid == os.getpid() or process_alive(pid):
            continue
        with contextlib.suppress(OSError):
            p.unlink()
            removed.append(p)
    return removed
