"""Rendering shared by the evacgym environments.

Frames look like the paper's Fig. 9: the walls in black, agents as discs of their true size
coloured by their overlap ``o_i = Σ_j (R_ij − r_ij)⁺`` (agents and walls in contact) on a colour
scale shown at the right, door lines dashed green where open and sliding door leaves in orange.

* :class:`SceneRenderer` draws one frame as an ``(H, W, 3)`` ``uint8`` array (matplotlib's Agg
  canvas, no window, no global pyplot state);
* :class:`HumanWindow` shows frames in a matplotlib window (``render_mode="human"``);
* :func:`save_video` writes frames to a GIF (Pillow, via imageio) or an MP4 (imageio-ffmpeg);
* :func:`record_episode` runs an episode of an ``rgb_array`` environment and saves it;
* :func:`agent_overlaps` computes overlaps from positions alone (for recorded trajectories).

matplotlib and imageio are optional (``pip install evacgym[plot]``); they are imported only when a
frame is drawn or saved.

Example (saving a GIF of a door-control episode)::

    import gymnasium as gym, evacgym
    from evacgym.envs.render import record_episode
    env = gym.make("evacgym/DoorControl-v2", n_agents=60, render_mode="rgb_array")
    record_episode(env, "door_control.gif", seed=0, fps=4)
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

import numpy as np

__all__ = ["SceneRenderer", "HumanWindow", "save_video", "record_episode", "agent_overlaps", "DEFAULT_OVERLAP_MAX"]

#: Top of the colour scale [m]: overlaps at or above it get the darkest colour.
DEFAULT_OVERLAP_MAX = 0.15


def _require(module: str, extra: str = "plot"):
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:  # pragma: no cover - depends on the installation
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            f"{module} is needed to render or save frames: pip install 'evacgym[{extra}]'"
        ) from exc


def agent_overlaps(x: np.ndarray, y: np.ndarray, walls: np.ndarray, radius: float | np.ndarray) -> np.ndarray:
    """Overlap of each agent [m]: ``Σ_j (R_i + R_j − r_ij)⁺`` over agents plus ``Σ_w (R_i − r_iw)⁺`` over
    wall segments ``(M, 4)``, ``r_iw`` the distance to the closest point. O(N²) numpy; fine for the
    few hundred agents of a frame."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n = len(x)
    rad = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,))
    out = np.zeros(n)
    if n == 0:
        return out
    dx = x[:, None] - x[None, :]
    dy = y[:, None] - y[None, :]
    r = np.hypot(dx, dy)
    g = rad[:, None] + rad[None, :] - r
    np.fill_diagonal(g, 0.0)
    out += np.clip(g, 0.0, None).sum(axis=1)
    walls = np.asarray(walls, dtype=np.float64).reshape(-1, 4)
    for x0, y0, x1, y1 in walls:
        sx, sy = x1 - x0, y1 - y0
        l2 = sx * sx + sy * sy
        t = np.clip(((x - x0) * sx + (y - y0) * sy) / l2, 0.0, 1.0) if l2 > 0 else np.zeros(n)
        d = np.hypot(x - (x0 + t * sx), y - (y0 + t * sy))
        out += np.clip(rad - d, 0.0, None)
    return out


class SceneRenderer:
    """Draws frames of one scene at a fixed size.

    Args:
        extent: ``(xmin, xmax, ymin, ymax)`` of the view [m]; keep it fixed for an environment so that
            every frame has the same shape.
        width: frame width [pixels]; the height follows from the extent (plus room for the colour bar).
        overlap_max: top of the overlap colour scale [m].
        cmap: matplotlib colour map for the overlap.
        radius: agent radius [m] (discs are drawn at their true size).
    """

    def __init__(self, extent: Sequence[float], *, width: int = 480, overlap_max: float = DEFAULT_OVERLAP_MAX,
                 cmap: str = "YlOrRd", radius: float = 0.23) -> None:
        xmin, xmax, ymin, ymax = (float(v) for v in extent)
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(f"extent must be (xmin, xmax, ymin, ymax) with xmax > xmin and ymax > ymin, got {extent!r}")
        if not (isinstance(width, int) and 64 <= width <= 4096):
            raise ValueError(f"width must be an integer in [64, 4096] pixels, got {width!r}")
        if not overlap_max > 0:
            raise ValueError(f"overlap_max must be > 0 m, got {overlap_max!r}")
        self.extent = (xmin, xmax, ymin, ymax)
        self.width = width
        self.overlap_max = float(overlap_max)
        self.cmap = cmap
        self.radius = float(radius)
        self._fig = None

    def _setup(self) -> None:
        _require("matplotlib")
        from matplotlib.figure import Figure
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib import cm, colors

        xmin, xmax, ymin, ymax = self.extent
        dpi = 100
        bar = 0.9  # inches for the colour bar
        w_in = self.width / dpi
        h_in = (w_in - bar) * (ymax - ymin) / (xmax - xmin) + 0.35
        # Even pixel sizes (video encoders want them).
        h_px = int(round(h_in * dpi / 2)) * 2
        w_px = int(round(w_in * dpi / 2)) * 2
        fig = Figure(figsize=(w_px / dpi, h_px / dpi), dpi=dpi)
        self._canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes((0.01, 0.01, (w_in - bar) / w_in - 0.02, 1 - 0.35 / (h_px / dpi) - 0.02))
        ax.set_xlim(xmin, xmax)
        ax.set_ylim(ymin, ymax)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xticks([])
        ax.set_yticks([])
        for s in ax.spines.values():
            s.set_visible(False)
        self._norm = colors.Normalize(vmin=0.0, vmax=self.overlap_max)
        import matplotlib

        self._cm = matplotlib.colormaps[self.cmap]
        cax = fig.add_axes(((w_in - bar + 0.15) / w_in, 0.1, 0.12 / w_in, 0.75))
        sm = cm.ScalarMappable(norm=self._norm, cmap=self._cm)
        cb = fig.colorbar(sm, cax=cax)
        cb.set_label("overlap [m]", fontsize=8)
        cb.ax.tick_params(labelsize=7)
        self._fig, self._ax = fig, ax
        self._title = fig.text(0.01, 1 - 0.25 / (h_px / dpi), "", fontsize=9, family="monospace")
        self._artists: list = []
        self.shape = (h_px, w_px, 3)

    def frame(self, walls: np.ndarray, x: np.ndarray, y: np.ndarray, overlap: np.ndarray | None = None, *,
              doors: Sequence[Sequence[float]] = (), leaves: Sequence[Sequence[float]] = (),
              regions: Sequence[Sequence[float]] = (), title: str = "") -> np.ndarray:
        """One frame as an ``(H, W, 3)`` ``uint8`` array.

        Args:
            walls: ``(M, 4)`` wall segments ``x0, y0, x1, y1`` [m].
            x, y: agent centres [m].
            overlap: overlap of each agent [m] (default: computed with :func:`agent_overlaps`).
            doors: open door lines ``(x0, y0, x1, y1)`` (dashed green).
            leaves: closed parts of controlled doors (thick orange, drawn over the walls).
            regions: rectangles ``(xmin, xmax, ymin, ymax)`` to outline (thin grey), e.g. the inner vestibule.
            title: text at the top left.
        """
        if self._fig is None:
            self._setup()
        from matplotlib.collections import EllipseCollection, LineCollection
        from matplotlib.patches import Rectangle

        for a in self._artists:
            a.remove()
        self._artists = []
        ax = self._ax
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        walls = np.asarray(walls, dtype=np.float64).reshape(-1, 4)
        if overlap is None:
            overlap = agent_overlaps(x, y, walls, self.radius)
        for r in regions:
            p = Rectangle((r[0], r[2]), r[1] - r[0], r[3] - r[2], fill=False, lw=0.6, ls=":", ec="0.5")
            ax.add_patch(p)
            self._artists.append(p)
        segs = [((w[0], w[1]), (w[2], w[3])) for w in walls]
        self._artists.append(ax.add_collection(LineCollection(segs, colors="k", linewidths=1.6)))
        if len(doors):
            dl = [((d[0], d[1]), (d[2], d[3])) for d in doors]
            self._artists.append(ax.add_collection(LineCollection(dl, colors="tab:green", linewidths=1.0,
                                                                  linestyles="dashed")))
        if len(leaves):
            ll = [((d[0], d[1]), (d[2], d[3])) for d in leaves]
            self._artists.append(ax.add_collection(LineCollection(ll, colors="tab:orange", linewidths=3.0)))
        if len(x):
            d = np.full(len(x), 2 * self.radius)
            ec = EllipseCollection(d, d, np.zeros(len(x)), units="xy", offsets=np.column_stack([x, y]),
                                   offset_transform=ax.transData, cmap=self._cm, norm=self._norm,
                                   edgecolors="0.25", linewidths=0.3)
            ec.set_array(np.asarray(overlap, dtype=np.float64))
            self._artists.append(ax.add_collection(ec))
        self._title.set_text(title)
        self._canvas.draw()
        buf = np.asarray(self._canvas.buffer_rgba())
        return np.ascontiguousarray(buf[..., :3])

    def close(self) -> None:
        self._fig = None
        self._artists = []


class HumanWindow:
    """A matplotlib window that shows frames at ``fps`` (``render_mode="human"``)."""

    def __init__(self, title: str = "evacgym", fps: float = 4.0) -> None:
        self.title = title
        self.fps = float(fps)
        self._fig = None

    def show(self, frame: np.ndarray) -> None:
        plt = _require("matplotlib.pyplot")
        if self._fig is None or not plt.fignum_exists(self._fig.number):
            plt.ion()
            h, w = frame.shape[:2]
            self._fig = plt.figure(self.title, figsize=(w / 100, h / 100), dpi=100)
            ax = self._fig.add_axes((0, 0, 1, 1))
            ax.set_axis_off()
            self._im = ax.imshow(frame)
        else:
            self._im.set_data(frame)
        self._fig.canvas.draw_idle()
        plt.pause(1.0 / self.fps)

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None


def save_video(frames: Sequence[np.ndarray], path: str | Path, fps: float = 4.0) -> Path:
    """Write ``frames`` (``(H, W, 3)`` uint8 arrays of one shape) to ``path``.

    ``.gif`` uses Pillow through imageio (loops forever); ``.mp4`` needs ``imageio-ffmpeg``
    (in the ``plot`` extra). Returns the path.
    """
    path = Path(path)
    frames = list(frames)
    if not frames:
        raise ValueError("frames must not be empty")
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps!r}")
    shape = frames[0].shape
    if any(f.shape != shape for f in frames) or len(shape) != 3 or shape[2] not in (3, 4):
        raise ValueError("frames must be (H, W, 3) arrays of one shape")
    iio = _require("imageio.v3")
    suffix = path.suffix.lower()
    if suffix == ".gif":
        iio.imwrite(path, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
    elif suffix in (".mp4", ".mov", ".mkv", ".avi"):
        _require("imageio_ffmpeg")
        iio.imwrite(path, np.stack(frames), extension=suffix, fps=fps, plugin="FFMPEG", macro_block_size=2)
    else:
        raise ValueError(f"path must end in .gif or .mp4 (or .mov/.mkv/.avi), got {path.name!r}")
    return path


def record_episode(env, path: str | Path | None = None, *, policy: Callable | None = None, seed: int | None = None,
                   max_steps: int | None = None, fps: float | None = None) -> list[np.ndarray]:
    """Run one episode of an environment made with ``render_mode="rgb_array"`` and collect its frames
    (one after reset, one after each step); save them to ``path`` (GIF/MP4) when given.

    ``policy(obs) -> action`` defaults to random actions from ``env.action_space`` (seeded by ``seed``).
    ``fps`` defaults to the environment's ``metadata["render_fps"]``. Returns the frames.
    """
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError(f"env must be made with render_mode='rgb_array', got {getattr(env, 'render_mode', None)!r}")
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    frames = [env.render()]
    steps = 0
    while max_steps is None or steps < max_steps:
        action = policy(obs) if policy is not None else env.action_space.sample()
        obs, _, terminated, truncated, _ = env.step(action)
        frames.append(env.render())
        steps += 1
        if terminated or truncated:
            break
    if path is not None:
        save_video(frames, path, fps if fps is not None else env.metadata.get("render_fps", 4))
    return frames


class FrameRendering:
    """``render()`` and ``close()`` for a Gymnasium env that draws its state with ``_frame()``.

    The env sets ``self._renderer = None`` and ``self._window = None`` in ``__init__``, names its
    window ``_window_title`` and says with ``_render_ready()`` whether ``reset()`` was called.
    Put this class before ``gymnasium.Env`` in the bases.
    """

    _window_title = "evacgym"

    def _render_ready(self) -> bool:  # pragma: no cover - overridden
        raise NotImplementedError

    def render(self):
        import gymnasium as gym

        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if not self._render_ready():
            raise RuntimeError("call reset() before render()")
        frame = self._frame()
        if self.render_mode == "rgb_array":
            return frame
        if self._window is None:
            self._window = HumanWindow(self._window_title, self.metadata["render_fps"])
        self._window.show(frame)
        return None

    def close(self) -> None:
        if self._window is not None:
            self._window.close()
            self._window = None
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
