"""Progress bars for long jobs (episodes, bench cells, reproductions): one helper for all of them.

``Progress`` shows a tqdm bar on stderr (count, rate, ETA) when tqdm is installed and stderr is
used; without tqdm it prints one line per finished item. Disabled, it prints nothing. Use it as a
context manager or call :meth:`Progress.close`; :func:`progress_iter` wraps an iterable.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

T = TypeVar("T")


class Progress:
    """A count-of-items bar with ETA on stderr.

    Args:
        total: number of items the job will really finish (the bar never overshoots it).
        enabled: ``False`` prints nothing (``--no-progress``).
        desc: the bar's label. unit: what one item is (``episode``, ``cell``, ...).
    """

    def __init__(self, total: int, enabled: bool = True, desc: str = "", unit: str = "it") -> None:
        self.total, self.done, self.unit, self.desc = int(total), 0, unit, desc
        self.enabled = bool(enabled) and self.total > 0
        self._bar: Any = None
        if self.enabled:
            try:
                from tqdm import tqdm

                self._bar = tqdm(total=self.total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True)
            except ImportError:
                self._bar = None

    def update(self, label: str = "", n: int = 1) -> None:
        """Mark ``n`` items finished; ``label`` (e.g. the last item's name) is shown beside the bar."""
        self.done += n
        if not self.enabled:
            return
        if self._bar is not None:
            if label:  # a label-only update (n=0: "evaluating ...") is drawn at once
                self._bar.set_postfix_str(label[:60], refresh=n == 0)
            self._bar.update(n)
        else:
            print(f"{self.desc + ' ' if self.desc else ''}[{self.done}/{self.total}] {label}".rstrip(),
                  file=sys.stderr, flush=True)

    def write(self, message: str) -> None:
        """Print a line above the bar without breaking it."""
        if self._bar is not None:
            self._bar.write(message, file=sys.stderr)
        else:
            print(message, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def progress_iter(items: Iterable[T], total: int | None = None, enabled: bool = True, desc: str = "",
                  unit: str = "it") -> Iterator[T]:
    """Yield ``items`` while a :class:`Progress` bar counts them (``total`` defaults to ``len(items)``)."""
    if total is None:
        total = len(items)  # type: ignore[arg-type]
    with Progress(total, enabled, desc, unit) as bar:
        for item in items:
            yield item
            bar.update()
