"""Animation files: GIF (Pillow) and MP4 (imageio-ffmpeg)."""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from formation_env.errors import ConfigError, DependencyNotInstalled
from formation_env.files import atomic_path
from formation_env.render.view import _validate_frame

# ----------------------------------------------------------------------------------------------
# Files
# ----------------------------------------------------------------------------------------------

_ANIMATION_SUFFIXES = (".gif", ".mp4")


def write_animation(frames: Sequence[np.ndarray], path: str | Path, fps: float = 10.0) -> Path:
    """Write frames to an animation file.

    ``.gif`` is written with imageio's pillow plugin (loops forever; note that Pillow merges
    consecutive identical frames into one longer frame). ``.mp4`` (H.264, yuv420p) needs
    imageio-ffmpeg; without it :class:`~formation_env.errors.DependencyNotInstalled` is raised with
    an install hint. Parent directories are created. The file is written to a temporary file in
    the same directory and renamed into place, so a failure leaves no half-written file.

    Args:
        frames: one or more (H, W, 3) uint8 frames, all of the same shape.
        path: target file; its suffix picks the format (``.gif`` or ``.mp4``).
        fps: frames per second (> 0).

    Returns:
        The path written.

    Raises:
        ValueError: unsupported suffix (the message names the supported ones).
        ConfigError: no frames, frames of mixed shapes or wrong dtype, fps not > 0.
        DependencyNotInstalled: ``.mp4`` without imageio-ffmpeg.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in _ANIMATION_SUFFIXES:
        raise ValueError(
            f"write_animation: unsupported file suffix {path.suffix!r} for {str(path)!r}; "
            f"supported: {', '.join(_ANIMATION_SUFFIXES)}"
        )
    fps = float(fps)
    if not (math.isfinite(fps) and fps > 0):
        raise ConfigError(f"write_animation fps must be finite and > 0, got {fps!r}")
    frames = list(frames)
    if not frames:
        raise ConfigError("write_animation frames must hold at least one frame, got 0")
    arrays = [_validate_frame(f, "write_animation") for f in frames]
    shape0 = arrays[0].shape
    for i, a in enumerate(arrays):
        if a.shape != shape0:
            raise ConfigError(
                f"write_animation frames must share one shape; frame 0 is {shape0}, frame {i} is {a.shape}"
            )

    if suffix == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise DependencyNotInstalled(
            "write_animation: writing .mp4 needs imageio-ffmpeg; "
            "install it with `pip install imageio-ffmpeg` (or write a .gif instead)"
        )

    with atomic_path(path) as tmp:
        if suffix == ".gif":
            import imageio.v3 as iio

            iio.imwrite(tmp, np.stack(arrays), extension=".gif", plugin="pillow", duration=1000.0 / fps, loop=0)
        else:
            import imageio.v2 as iio2

            # H.264 / yuv420p needs even sizes: pad odd frames by one edge row / column (no resampling)
            pad = ((0, shape0[0] % 2), (0, shape0[1] % 2), (0, 0))
            if pad[0][1] or pad[1][1]:
                arrays = [np.pad(a, pad, mode="edge") for a in arrays]
            writer = iio2.get_writer(
                tmp,
                format="FFMPEG",
                mode="I",
                fps=fps,
                codec="libx264",
                pixelformat="yuv420p",
                macro_block_size=1,
            )
            try:
                for a in arrays:
                    writer.append_data(a)
            finally:
                writer.close()
    return path


