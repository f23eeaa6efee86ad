"""The ``render_mode="human"`` window (pyplot imported lazily, only when a display exists)."""

from __future__ import annotations

import contextlib
import os
import warnings
from typing import Any

import numpy as np

from formation_env.render.style import _NON_INTERACTIVE_BACKENDS
from formation_env.render.view import _validate_frame

# ----------------------------------------------------------------------------------------------
# Human window
# ----------------------------------------------------------------------------------------------


def _display_available() -> bool:
    """True when a window can be shown: DISPLAY / WAYLAND_DISPLAY set, or MPLBACKEND interactive."""
    backend = os.environ.get("MPLBACKEND", "").strip()
    if backend:
        return backend.lower() not in _NON_INTERACTIVE_BACKENDS
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class HumanWindow:
    """Shows frames in a window for ``render_mode="human"``.

    pyplot is imported lazily on the first :meth:`show`, and only when a display exists
    (``DISPLAY`` / ``WAYLAND_DISPLAY`` set, or ``MPLBACKEND`` names an interactive backend).
    Without one — or when pyplot ends up on a non-interactive backend — it warns once and every
    call does nothing. If the user closes the window, the next :meth:`show` opens a new one.
    """

    def __init__(self, title: str = "formation_env") -> None:
        self.title = str(title)
        self._disabled = False
        self._warned = False
        self._plt: Any = None
        self._fig: Any = None
        self._image: Any = None

    def _disable(self, reason: str) -> None:
        self._disabled = True
        if not self._warned:
            self._warned = True
            warnings.warn(f"render_mode='human': {reason}; frames are not shown", UserWarning, stacklevel=3)

    def show(self, frame: np.ndarray) -> None:
        """Show one (H, W, 3) uint8 frame (no-op, after one warning, when there is no display)."""
        frame = _validate_frame(frame, "HumanWindow.show")
        if self._disabled:
            return
        if self._plt is None:
            if not _display_available():
                self._disable("no display found (DISPLAY / WAYLAND_DISPLAY unset, MPLBACKEND not interactive)")
                return
            import matplotlib
            import matplotlib.pyplot as plt

            if matplotlib.get_backend().lower() in _NON_INTERACTIVE_BACKENDS:
                self._disable(f"matplotlib backend {matplotlib.get_backend()!r} is not interactive")
                return
            self._plt = plt
        plt = self._plt
        if self._fig is None or not plt.fignum_exists(self._fig.number):
            self._fig = plt.figure(self.title)
            self._fig.clear()
            ax = self._fig.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.set_axis_off()
            self._image = ax.imshow(frame, interpolation="nearest")
            plt.show(block=False)
        else:
            self._image.set_data(frame)
        self._fig.canvas.draw_idle()
        plt.pause(0.001)

    def close(self) -> None:
        """Close the window if one was opened (idempotent)."""
        if self._plt is not None and self._fig is not None:
            with contextlib.suppress(Exception):
                self._plt.close(self._fig)
        self._fig = None
        self._image = None


