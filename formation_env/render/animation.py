"""Animation files: GIF (Pillow) and MP4 (imageio-ffmpeg)."""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from formation_env.errors import ConfigError, DependencyNotInstalled
from formation_env.files import atomic_path
from formation_env.render.view import _validate_frame, checked_suffix

# ----------------------------------------------------------------------------------------------
# Files
# ----------------------------------------------------------------------------------------------

_ANIMATION_SUFFIXES = (".gif", ".mp4")


GIF_COLORS = 32
"""Default GIF palette size (one palette for the whole animation, no dithering)."""

MAX_WIDTH = 480
"""Default largest animation width [pixels]; wider frames are downscaled (aspect kept)."""


def write_animation(frames: Sequence[np.ndarray], path: str | Path, fps: float = 10.0, *,
                    max_width: int | None = MAX_WIDTH, colors: int = GIF_COLORS) -> Path:
    """Write frames to an animation file.

    ``.gif``: frames wider than ``max_width`` are downscaled (Lanczos, aspect kept), quantised to
    one shared palette of ``colors`` colours without dithering and written with Pillow (each later
    frame stores only the pixels that changed, the rest transparent); it loops forever. With the
    defaults (480 px, 32 colours) 30 s of a rendered episode at 6 fps is under 1 MB (about 0.9 MB;
    at 10 fps about 1.4 MB, docs/cli.md); lower ``fps`` (fewer frames per second of playback),
    ``max_width`` or ``colors`` make it smaller. ``.mp4`` (H.264, yuv420p, much smaller still)
    needs imageio-ffmpeg; without it :class:`~formation_env.errors.DependencyNotInstalled`
    is raised with an install hint (``colors`` does not apply). Parent directories are created.
    The file is written to a temporary file in the same directory and renamed into place, so a
    failure leaves no half-written file.

    Args:
        frames: one or more (H, W, 3) uint8 frames, all of the same shape.
        path: target file; its suffix picks the format (``.gif`` or ``.mp4``).
        fps: frames per second of playback (> 0).
        max_width: largest width [pixels] (>= 16), or None to keep the frames' size.
        colors: GIF palette size, 2..256.

    Returns:
        The path written.

    Raises:
        ValueError: unsupported suffix (the message names the supported ones).
        ConfigError: no frames, frames of mixed shapes or wrong dtype, fps not > 0, bad
            ``max_width`` or ``colors``.
        DependencyNotInstalled: ``.mp4`` without imageio-ffmpeg.
    """
    path = Path(path)
    suffix = checked_suffix(path, _ANIMATION_SUFFIXES, "write_animation")
    fps = float(fps)
    if not (math.isfinite(fps) and fps > 0):
        raise ConfigError(f"write_animation fps must be finite and > 0, got {fps!r}")
    if max_width is not None and (isinstance(max_width, bool) or not isinstance(max_width, (int, np.integer))
                                  or max_width < 16):
        raise ConfigError(f"write_animation max_width must be an int >= 16 pixels or None, got {max_width!r}")
    if isinstance(colors, bool) or not isinstance(colors, (int, np.integer)) or not 2 <= colors <= 256:
        raise ConfigError(f"write_animation colors must be an int in [2, 256], got {colors!r}")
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
    if max_width is not None and shape0[1] > max_width:
        arrays = _downscale(arrays, int(max_width))
        shape0 = arrays[0].shape

    with atomic_path(path) as tmp:
        if suffix == ".gif":
            _write_gif(arrays, tmp, fps, int(colors))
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


def _downscale(arrays: list[np.ndarray], width: int) -> list[np.ndarray]:
    """Frames resized to ``width`` pixels (Lanczos), height by the same factor (at least 1 pixel)."""
    from PIL import Image

    h, w = arrays[0].shape[:2]
    height = max(1, round(h * width / w))
    return [np.asarray(Image.fromarray(a).resize((width, height), Image.Resampling.LANCZOS)) for a in arrays]


def _write_gif(arrays: list[np.ndarray], path: Path, fps: float, colors: int) -> None:
    """One shared palette of ``colors`` colours, no dithering; Pillow's ``optimize`` stores each later frame
    cropped to the box that changed, with unchanged pixels transparent (a free palette index)."""
    from PIL import Image

    step = max(1, len(arrays) // 12)
    sample = Image.fromarray(np.concatenate(arrays[::step], axis=0))
    palette_img = sample.quantize(colors=colors, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
    out = [Image.fromarray(a).quantize(palette=palette_img, dither=Image.Dither.NONE) for a in arrays]
    duration = max(10, int(round(1000.0 / fps / 10.0)) * 10)  # GIF delays are in 1/100 s
    out[0].save(path, format="GIF", save_all=True, append_images=out[1:], duration=duration, loop=0,
                optimize=True)
