"""Tests of formation_env.render: hand-built RenderView objects, pixels checked where we know them."""

from __future__ import annotations

import dataclasses
import importlib.util
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_rgb

import formation_env
from formation_env import render
from formation_env.errors import ConfigError, DependencyNotInstalled
from formation_env.render import (
    FOLLOWER_COLORS,
    LEADER_COLOR,
    HumanWindow,
    Renderer,
    RenderView,
    agent_colors,
    plot_trajectories,
    write_animation,
)

ROOT = Path(__file__).resolve().parents[1]

# Arena (0, 10) x (0, 10) drawn at 640 x 480: 5 % margin -> y in [-0.5, 10.5] over 480 px,
# x widened to the pixel aspect -> [-2.3333, 12.3333] over 640 px; 43.636 px per metre.
W, H = 640, 480
PX_PER_M = 480 / 11.0
X_LEFT = 5.0 - 320 / PX_PER_M
Y_TOP = 10.5


def to_pixel(x: float, y: float) -> tuple[int, int]:
    """(row, col) of the world point (x, y) [m] in a 640x480 frame of the 10 m x 10 m arena."""
    return int(round(Y_TOP * PX_PER_M - y * PX_PER_M)), int(round((x - X_LEFT) * PX_PER_M))


def make_view(
    poses: list[tuple[float, float, float]] | None = None,
    *,
    agents: tuple[str, ...] | None = None,
    n_sonar: int = 0,
    sonar_angle: float | None = None,
    sonar_range: float = 3.0,
    range_max: float = 4.0,
    trails: np.ndarray | None = None,
    obstacles: bool = False,
    goal: bool = False,
    text: tuple[str, ...] = (),
    time: float = 0.0,
) -> RenderView:
    """A 10 m x 10 m world with robots at ``poses`` (default: none); everything else empty unless asked."""
    poses_a = np.zeros((0, 3)) if poses is None else np.asarray(poses, dtype=float).reshape(-1, 3)
    n = len(poses_a)
    if agents is None:
        agents = tuple(["leader_0"] + [f"follower_{i}" for i in range(n - 1)])[:n]
    boxes = np.column_stack([poses_a, np.full(n, 0.5), np.full(n, 0.35)])
    if n_sonar:
        base = np.linspace(-np.pi / 2, np.pi / 2, n_sonar) if sonar_angle is None else np.full(n_sonar, sonar_angle)
        angles = poses_a[:, 2:3] + base[None, :] if sonar_angle is None else np.broadcast_to(base, (n, n_sonar))
        angles = np.array(angles, dtype=float)
        origins = np.repeat(poses_a[:, None, :2], n_sonar, axis=1)
    else:
        angles = np.zeros((n, 0))
        origins = np.zeros((n, 0, 2))
    leader_of = np.array([-1] + [0] * (n - 1), dtype=int)[:n]
    targets = poses_a[:, :2] + np.array([-0.8, 0.8])
    if n:
        targets[0] = np.nan
    return RenderView(
        arena=(0.0, 10.0, 0.0, 10.0),
        circles=np.array([[2.0, 2.0, 0.6]]) if obstacles else np.zeros((0, 3)),
        ellipses=np.array([[8.0, 2.0, 0.9, 0.4, 0.5]]) if obstacles else np.zeros((0, 5)),
        polygons=np.array([[[1.0, 7.0], [2.0, 7.0], [2.0, 8.0], [np.nan, np.nan]]])
        if obstacles
        else np.zeros((0, 3, 2)),
        segments=np.array([[6.0, 9.0, 9.0, 9.0]]) if obstacles else np.zeros((0, 4)),
        agents=agents,
        boxes=boxes,
        poses=poses_a,
        estimated_poses=poses_a + np.array([0.3, -0.3, 0.2]),
        sonar_origins=origins,
        sonar_angles=angles,
        sonar_ranges=np.full((n, n_sonar), sonar_range),
        sonar_fired=np.ones((n, n_sonar), dtype=bool),
        sonar_valid=np.ones((n, n_sonar), dtype=bool),
        range_max=np.full(n, range_max),
        cone_width=np.radians(15.0),
        goal=np.array([9.0, 9.0]) if goal else None,
        goal_tolerance=0.5,
        formation_targets=targets,
        leader_of=leader_of,
        trails=np.zeros((0, n, 2)) if trails is None else trails,
        time=time,
        text=text,
        reference_path=np.column_stack([np.linspace(0.5, 9.5, 30), 5 + np.sin(np.linspace(0, 6, 30))]),
    )


def full_view(time: float = 1.5) -> RenderView:
    """Six robots with eight sonars each, obstacles, goal, trails and text lines."""
    poses = [(1.5 + 1.4 * i, 4.0 + 0.3 * i, 0.2 * i) for i in range(6)]
    trails = np.array(poses)[None, :, :2] + np.linspace(-1.0, 0.0, 20)[:, None, None] * np.array([1.0, 0.2])
    return make_view(poses, n_sonar=8, trails=trails, obstacles=True, goal=True, text=("MDE 1.2", "MAX 3.4"), time=time)


def rgb(color: str) -> np.ndarray:
    return np.array(to_rgb(color)) * 255


def close_to(pixel: np.ndarray, color: str, tol: float = 12.0) -> bool:
    return bool(np.all(np.abs(pixel.astype(float) - rgb(color)) <= tol))


@pytest.fixture(scope="module")
def renderer() -> Renderer:
    r = Renderer(W, H)
    yield r
    r.close()


# ---------------------------------------------------------------------------------------------- frames


def test_draw_returns_uint8_frame_with_rich_content(renderer: Renderer) -> None:
    frame = renderer.draw(full_view())
    assert frame.shape == (H, W, 3)
    assert frame.dtype == np.uint8
    assert frame.flags["C_CONTIGUOUS"]
    n_colours = len(np.unique(frame.reshape(-1, 3), axis=0))
    assert n_colours > 200


def test_frame_size_follows_constructor() -> None:
    r = Renderer(333, 217)
    try:
        assert r.draw(full_view()).shape == (217, 333, 3)
    finally:
        r.close()


def test_empty_world_is_arena_only(renderer: Renderer) -> None:
    frame = renderer.draw(make_view())
    assert close_to(frame[to_pixel(5.0, 5.0)], "#ffffff", tol=0)  # arena floor
    assert close_to(frame[to_pixel(-1.5, 5.0)], render._OUTSIDE_FACE, tol=0)  # outside the arena


def test_robot_drawn_at_its_place(renderer: Renderer) -> None:
    empty = renderer.draw(make_view())
    # leader heading +x at (3, 7), follower heading +x at (7, 2)
    frame = renderer.draw(make_view([(3.0, 7.0, 0.0), (7.0, 2.0, 0.0)]))
    for (x, y), color in (((3.0, 7.0), LEADER_COLOR), ((7.0, 2.0), FOLLOWER_COLORS[0])):
        # a point inside the body, behind the centre (the heading tick runs forward from the centre)
        r, c = to_pixel(x - 0.25, y + 0.15)
        assert close_to(frame[r, c], color), (frame[r, c], color)
        assert close_to(empty[r, c], "#ffffff", tol=0)
        # the heading tick: black, ahead of the centre
        r, c = to_pixel(x + 0.3, y)
        assert np.all(frame[r, c] < 60)
    # only pixels near the robots change (plus their links / labels / targets): far corner untouched
    r, c = to_pixel(9.0, 9.5)
    assert np.array_equal(frame[r, c], empty[r, c])


def test_heading_is_drawn_counter_clockwise(renderer: Renderer) -> None:
    # theta = +pi/2 means facing +y (up in the image): the tick is above the centre, not below
    frame = renderer.draw(make_view([(5.0, 5.0, np.pi / 2)]))
    assert np.all(frame[to_pixel(5.0, 5.35)] < 60)
    assert close_to(frame[to_pixel(5.0, 4.65)], LEADER_COLOR)


def test_agent_label_drawn_above_its_robot(renderer: Renderer) -> None:
    view = dataclasses.replace(make_view([(3.0, 7.0, 0.0)]), reference_path=None, estimated_poses=None)
    frame = renderer.draw(view)
    top, left = to_pixel(2.0, 8.2)
    bottom, right = to_pixel(4.0, 7.55)
    region = frame[top:bottom, left:right].reshape(-1, 3).astype(int)
    reddish = (region[:, 0] > 150) & (region[:, 1] < 140) & (region[:, 2] < 140)
    assert reddish.sum() >= 15  # the red "leader_0" glyphs
    renamed = renderer.draw(dataclasses.replace(view, agents=("leader_X",)))
    assert not np.array_equal(renamed[top:bottom, left:right], frame[top:bottom, left:right])
    # the body itself and the area below it carry no label
    r, c = to_pixel(3.0, 6.2)
    assert close_to(frame[r, c], "#ffffff", tol=0)


def test_rotated_body_is_an_oriented_rectangle(renderer: Renderer) -> None:
    theta = np.pi / 4
    view = make_view([(5.0, 5.0, theta)])
    view = dataclasses.replace(
        view, boxes=np.array([[5.0, 5.0, theta, 0.9, 0.25]]), estimated_poses=None, reference_path=None
    )
    frame = renderer.draw(view)
    c, s = np.cos(theta), np.sin(theta)

    def world(lx: float, ly: float) -> tuple[int, int]:  # body frame -> pixel
        return to_pixel(5.0 + c * lx - s * ly, 5.0 + s * lx + c * ly)

    for lx, ly in [(-0.6, 0.15), (-0.6, -0.15), (0.6, 0.15), (-0.3, -0.15)]:
        assert close_to(frame[world(lx, ly)], LEADER_COLOR), (lx, ly)
    for lx, ly in [(0.0, 0.45), (0.0, -0.45), (-1.1, 0.0)]:
        assert close_to(frame[world(lx, ly)], "#ffffff", tol=0), (lx, ly)


def test_sonar_cone_reaches_the_reading_and_can_be_hidden() -> None:
    # one robot at the centre, one sonar pointing +y reading 3 m (max 4 m)
    view = make_view([(5.0, 5.0, 0.0)], n_sonar=1, sonar_angle=np.pi / 2, sonar_range=3.0)
    with_sonar = Renderer(W, H, show_sonar=True).draw(view)
    without = Renderer(W, H, show_sonar=False).draw(view)
    inside = to_pixel(5.0, 7.5)  # 2.5 m along the boresight: inside the wedge
    beyond = to_pixel(5.0, 8.5)  # 3.5 m: beyond the reading
    assert close_to(without[inside], "#ffffff", tol=0)
    px = with_sonar[inside].astype(int)
    assert px[0] > 230 and px[2] < 200  # amber tint over white
    assert close_to(with_sonar[beyond], "#ffffff", tol=0)
    # a padding transducer is not drawn
    padded = dataclasses.replace(view, sonar_valid=np.zeros((1, 1), dtype=bool))
    assert close_to(Renderer(W, H).draw(padded)[inside], "#ffffff", tol=0)


def test_trails_drawn_and_can_be_hidden() -> None:
    trail = np.stack([np.linspace(1.0, 4.0, 10), np.full(10, 8.0)], axis=1)[:, None, :]
    view = make_view([(4.0, 8.0, 0.0)], trails=trail)
    point = to_pixel(2.0, 8.0)
    assert not close_to(Renderer(W, H, show_trails=True).draw(view)[point], "#ffffff", tol=20)
    assert close_to(Renderer(W, H, show_trails=False).draw(view)[point], "#ffffff", tol=0)


def test_obstacles_and_goal_drawn(renderer: Renderer) -> None:
    frame = renderer.draw(make_view(obstacles=True, goal=True))
    assert close_to(frame[to_pixel(2.0, 2.0)], render._OBSTACLE_FACE)  # circle centre
    assert close_to(frame[to_pixel(8.0, 2.0)], render._OBSTACLE_FACE)  # ellipse centre
    assert close_to(frame[to_pixel(1.8, 7.3)], render._OBSTACLE_FACE)  # NaN-padded triangle
    assert close_to(frame[to_pixel(9.0, 9.0)], render._GOAL_COLOR, tol=30)  # goal star
    assert not close_to(frame[to_pixel(9.0, 8.65)], "#ffffff", tol=3)  # tinted tolerance disc


def test_two_draws_identical_and_independent_of_history() -> None:
    r = Renderer(W, H)
    a, b = full_view(1.0), make_view([(5.0, 5.0, 1.0)], n_sonar=3)
    first = r.draw(a)
    assert np.array_equal(first, r.draw(a))
    r.draw(b)
    r.draw(make_view())
    assert np.array_equal(first, r.draw(a))
    assert np.array_equal(first, Renderer(W, H).draw(a))
    r.close()


def test_frames_differ_when_the_time_stamp_changes(renderer: Renderer) -> None:
    assert not np.array_equal(renderer.draw(full_view(1.0)), renderer.draw(full_view(2.0)))


def test_draw_does_not_change_the_view(renderer: Renderer) -> None:
    view = full_view()
    copies = {
        f.name: np.copy(getattr(view, f.name))
        for f in dataclasses.fields(view)
        if isinstance(getattr(view, f.name), np.ndarray)
    }
    for name in copies:
        getattr(view, name).flags.writeable = False  # any in-place write would raise
    renderer.draw(view)
    for name, before in copies.items():
        np.testing.assert_array_equal(getattr(view, name), before)


def test_many_draws_create_no_figures_and_no_artists() -> None:
    from matplotlib._pylab_helpers import Gcf

    before = Gcf.get_num_fig_managers()
    r = Renderer(W, H)
    r.draw(full_view(0.0))
    n_children = len(r._ax.get_children())
    fig = r._fig
    for k in range(50):
        r.draw(full_view(0.1 * k))
    assert Gcf.get_num_fig_managers() == before
    assert r._fig is fig
    assert len(r._ax.get_children()) == n_children
    r.close()


def test_draw_never_imports_pyplot() -> None:
    code = (
        "import sys, numpy as np\n"
        "sys.path.insert(0, 'tests')\n"
        "from test_render import full_view\n"
        "from formation_env.render import Renderer\n"
        "r = Renderer(); [r.draw(full_view(0.1 * k)) for k in range(3)]; r.close()\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'\n"
    )
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr


def test_close_is_idempotent_and_draw_after_close_works() -> None:
    r = Renderer(W, H)
    frame = r.draw(full_view())
    r.close()
    r.close()
    assert np.array_equal(r.draw(full_view()), frame)
    r.close()


# ---------------------------------------------------------------------------------------------- validation


def test_agent_colors_leader_distinct() -> None:
    cols = agent_colors(("leader_0", "follower_0", "follower_1"))
    assert cols[0] == LEADER_COLOR and LEADER_COLOR not in cols[1:] and cols[1] != cols[2]
    # with leader_of, the -1 entry is the leader whatever its name
    assert agent_colors(("a", "b"), np.array([1, -1])) == [FOLLOWER_COLORS[0], LEADER_COLOR]


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("boxes", np.zeros((2, 4)), r"RenderView.boxes must have shape \(2, 5\)"),
        ("sonar_ranges", np.zeros((2, 3)), r"RenderView.sonar_ranges must have shape \(2, 8\)"),
        ("leader_of", np.array([-1, 1]), r"RenderView.leader_of entries"),
        ("leader_of", np.array([-1.0, 0.0]), r"RenderView.leader_of must be an integer array"),
        ("arena", (0.0, -1.0, 0.0, 1.0), r"RenderView.arena must satisfy x_min < x_max"),
        ("poses", np.full((2, 3), np.nan), r"RenderView.poses must be finite"),
        ("range_max", np.zeros(2), r"RenderView.range_max must be finite and > 0"),
        ("cone_width", -0.1, r"RenderView.cone_width"),
        ("text", "MDE", r"RenderView.text must be a sequence of str"),
    ],
)
def test_bad_view_rejected(field: str, value: object, match: str) -> None:
    base = make_view([(1.0, 1.0, 0.0), (2.0, 2.0, 0.0)], n_sonar=8)
    with pytest.raises(ConfigError, match=match):
        dataclasses.replace(base, **{field: value})


@pytest.mark.parametrize("size", [0, 8, 10_000, 64.0, True])
def test_bad_renderer_size_rejected(size: object) -> None:
    with pytest.raises(ConfigError, match="Renderer width must be an int in"):
        Renderer(width=size)  # type: ignore[arg-type]


def test_draw_rejects_non_view(renderer: Renderer) -> None:
    with pytest.raises(ConfigError, match="needs a RenderView"):
        renderer.draw({"arena": (0, 1, 0, 1)})  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------- human


def test_human_window_without_display_warns_once(monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "MPLBACKEND"):
        monkeypatch.delenv(var, raising=False)
    win = HumanWindow()
    frame = np.zeros((20, 30, 3), dtype=np.uint8)
    with pytest.warns(UserWarning, match="no display"):
        win.show(frame)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a second warning would raise here
        win.show(frame)
        win.close()
        win.close()


def test_human_window_non_interactive_backend_counts_as_no_display(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    with pytest.warns(UserWarning, match="no display"):
        HumanWindow().show(np.zeros((4, 4, 3), dtype=np.uint8))


def test_human_window_rejects_bad_frame() -> None:
    with pytest.raises(ConfigError, match=r"\(H, W, 3\) uint8"):
        HumanWindow().show(np.zeros((4, 4), dtype=np.uint8))


# ---------------------------------------------------------------------------------------------- files


def distinct_frames(k: int, h: int = 48, w: int = 64) -> list[np.ndarray]:
    frames = []
    for i in range(k):
        f = np.zeros((h, w, 3), dtype=np.uint8)
        f[:, : (i + 1) * w // (k + 1)] = (200, 40 + 20 * i, 90)
        frames.append(f)
    return frames


def test_write_gif_round_trip(tmp_path: Path) -> None:
    import imageio.v3 as iio

    target = tmp_path / "deep" / "er" / "anim.gif"
    out = write_animation(distinct_frames(7), target, fps=5.0)
    assert out == target and target.is_file()
    back = iio.imread(target, index=None)
    assert back.shape[:3] == (7, 48, 64)
    assert iio.immeta(target, index=0)["duration"] == pytest.approx(200, abs=10)  # 1/fps in ms
    assert sorted(p.name for p in target.parent.iterdir()) == ["anim.gif"]  # no temp file left


def test_write_gif_of_rendered_frames(tmp_path: Path, renderer: Renderer) -> None:
    import imageio.v3 as iio

    frames = [renderer.draw(full_view(0.5 * k)) for k in range(3)]
    back = iio.imread(write_animation(frames, tmp_path / "run.gif", max_width=None), index=None)
    assert back.shape[:3] == (3, H, W)
    # the default downscales to 480 px wide (aspect kept) and quantises to 32 colours
    small = iio.imread(write_animation(frames, tmp_path / "small.gif"), index=None)
    assert small.shape[:3] == (3, 360, 480)
    assert len(np.unique(small.reshape(-1, small.shape[-1])[:, :3], axis=0)) <= 32
    few = iio.imread(write_animation(frames, tmp_path / "few.gif", colors=8), index=None)
    assert len(np.unique(few.reshape(-1, few.shape[-1])[:, :3], axis=0)) <= 8


@pytest.mark.parametrize("kw,match", [({"max_width": 8}, "max_width must be an int >= 16"),
                                      ({"max_width": 3.5}, "max_width must be an int >= 16"),
                                      ({"colors": 1}, r"colors must be an int in \[2, 256\]"),
                                      ({"colors": 300}, r"colors must be an int in \[2, 256\], got 300")])
def test_write_animation_rejects_bad_size_and_palette(tmp_path: Path, kw: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        write_animation(distinct_frames(2), tmp_path / "a.gif", **kw)


def test_a_30_s_gif_of_a_rendered_episode_is_under_1_mb_by_default(tmp_path: Path) -> None:
    """180 frames at 6 fps = 30 s of playback, rendered by the env's default renderer (640 x 480,
    fired sonar cones), written with write_animation's defaults (480 px, 32 colours)."""
    res = formation_env.run_episode("fujimori2018_large_obstacle", seed=0, record_frames=True, frame_every=3,
                                    max_cycles=537)
    assert len(res.frames) == 180  # the first frame and one every 3 steps
    path = write_animation(res.frames, tmp_path / "ep.gif", fps=6.0)
    assert path.stat().st_size < 1_000_000, path.stat().st_size


@pytest.mark.skipif(importlib.util.find_spec("imageio_ffmpeg") is None, reason="imageio-ffmpeg not installed")
def test_write_mp4_round_trip(tmp_path: Path) -> None:
    import imageio.v2 as iio2

    target = write_animation(distinct_frames(6), tmp_path / "anim.mp4", fps=4.0)
    reader = iio2.get_reader(str(target))
    try:
        assert sum(1 for _ in reader) == 6
        assert tuple(reader.get_meta_data()["size"]) == (64, 48)
    finally:
        reader.close()


def test_mp4_without_ffmpeg_raises_dependency_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(
        render.importlib.util,
        "find_spec",
        lambda name, *a: None if name == "imageio_ffmpeg" else real(name, *a),
    )
    with pytest.raises(DependencyNotInstalled, match="pip install imageio-ffmpeg"):
        write_animation(distinct_frames(2), tmp_path / "a.mp4")
    assert not (tmp_path / "a.mp4").exists()


def test_unsupported_suffix_raises_value_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"unsupported file suffix '\.avi'.*\.gif, \.mp4"):
        write_animation(distinct_frames(2), tmp_path / "a.avi")


@pytest.mark.parametrize(
    ("frames", "fps", "match"),
    [
        ([], 10.0, "at least one frame"),
        ([np.zeros((4, 4, 3), np.uint8), np.zeros((4, 5, 3), np.uint8)], 10.0, "share one shape"),
        ([np.zeros((4, 4, 3), np.float32)], 10.0, r"\(H, W, 3\) uint8"),
        ([np.zeros((4, 4, 3), np.uint8)], 0.0, "fps must be finite and > 0"),
    ],
)
def test_write_animation_bad_input(tmp_path: Path, frames: list, fps: float, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        write_animation(frames, tmp_path / "a.gif", fps=fps)


def test_write_animation_failure_leaves_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from PIL import Image

    def broken(self: object, path: Path, *args: object, **kwargs: object) -> None:
        Path(path).write_bytes(b"GIF89a half")  # a partial write, then a crash
        raise OSError("disk full")

    monkeypatch.setattr(Image.Image, "save", broken)
    target = tmp_path / "anim.gif"
    target.write_bytes(b"old")
    with pytest.raises(OSError, match="disk full"):
        write_animation(distinct_frames(2), target)
    assert target.read_bytes() == b"old"  # the old file is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["anim.gif"]


def test_plot_trajectories_writes_png(tmp_path: Path) -> None:
    import imageio.v3 as iio

    view = full_view()
    t = np.linspace(0, 1, 40)
    true_xy = np.stack([np.column_stack([1 + 8 * t, 2 + i + np.sin(3 * t)]) for i in range(6)], axis=1)
    target = plot_trajectories(
        true_xy,
        view.agents,
        tmp_path / "plots" / "traj.png",
        estimated_xy=true_xy + 0.05,
        view=view,
        markers=[(10, "t = 2.5 s", "^"), (-1, "final", "D")],
        title="six robots",
    )
    data = target.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    img = iio.imread(target)
    assert img.ndim == 3 and len(np.unique(img.reshape(-1, img.shape[-1]), axis=0)) > 50
    # without a view, too
    assert plot_trajectories(true_xy[:, :2], ("leader_0", "follower_0"), tmp_path / "b.png").stat().st_size > 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"agents": ("leader_0",)}, "agents must name N=2 robots"),
        ({"markers": [(40, "late", "o")]}, r"time_index must be an int in \[-40, 40\)"),
        ({"estimated_xy": np.zeros((39, 2, 2))}, "estimated_xy must have the shape"),
    ],
)
def test_plot_trajectories_bad_input(tmp_path: Path, kwargs: dict, match: str) -> None:
    args = {"true_xy": np.zeros((40, 2, 2)), "agents": ("leader_0", "follower_0"), "path": tmp_path / "p.png"}
    args.update(kwargs)
    with pytest.raises(ConfigError, match=match):
        plot_trajectories(**args)


def test_plot_trajectories_unsupported_suffix(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"\.png, \.pdf, \.svg"):
        plot_trajectories(np.zeros((3, 1, 2)), ("leader_0",), tmp_path / "p.jpg")
