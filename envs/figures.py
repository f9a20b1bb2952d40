"""Figures people can read: map PNGs with a title, a colour legend, a metre scale and the
robot, the driven path, the plan and the goal; a legend strip for animation frames.

matplotlib (Agg, through ``matplotlib.figure.Figure``: no pyplot state, no display).
Rasters are ``[nx, ny, 3]`` uint8 on a :class:`~offroad.mapping.grid.GridSpec`; figures
put north up with world axes in metres.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from offroad.envs.images import (
    colorize_labels,
    occupancy_grey,
    raster_to_image,
    scale_bar_length,
)
from offroad.envs.render import cost_colors, nav2_palette
from offroad.mapping.atomic import atomic_write_bytes
from offroad.mapping.grid import GridSpec

#: Legend of a Nav2 costmap as :func:`offroad.envs.render.nav2_colors` paints it.
COST_LEGEND: tuple[tuple[str, int], ...] = (
    ("free (cost 0)", 0),
    ("cost 0.5", 126),
    ("costly (cost 1)", 252),
    ("inscribed (robot would touch)", 253),
    ("lethal", 254),
    ("known free only", 255),
)

#: Legend of a traversability raster as :func:`offroad.envs.render.cost_colors` paints it.
TRAVERSABILITY_LEGEND: tuple[tuple[str, tuple[int, int, int]], ...] = (
    ("free (cost 0)", (40, 170, 70)),
    ("cost 0.5", (135, 160, 50)),
    ("costly (cost 1)", (230, 150, 30)),
    ("lethal", (150, 20, 20)),
    ("free space only (no elevation)", (70, 70, 70)),
    ("never observed", (0, 0, 0)),
)

#: Legend of an occupancy raster painted white (free) to black (occupied), grey unknown.
OCCUPANCY_LEGEND: tuple[tuple[str, tuple[int, int, int]], ...] = (
    ("free (p = 0)", (255, 255, 255)),
    ("p = 0.25", (191, 191, 191)),
    ("p = 0.75", (64, 64, 64)),
    ("occupied (p = 1)", (0, 0, 0)),
    ("unknown (p = 0.5)", (128, 128, 128)),
)

PLAN_COLOR = (60, 140, 255)
DRIVEN_COLOR = (255, 255, 255)
GOAL_COLOR = (255, 60, 200)
ROBOT_COLOR = (255, 230, 0)


def cost_legend() -> tuple[tuple[str, tuple[int, int, int]], ...]:
    """:data:`COST_LEGEND` with its colours."""
    palette = nav2_palette()
    entries = [(name, tuple(int(c) for c in palette[v])) for name, v in COST_LEGEND]
    return (*entries, ("never observed", (0, 0, 0)))


def class_legend() -> tuple[tuple[str, tuple[int, int, int]], ...]:
    """Each semantic class's name and colour (``NONE`` as "no data")."""
    from offroad.sim.semantics import CLASS_TABLE, SemanticClass

    names = {SemanticClass.NONE: "no data"}
    return tuple(
        (names.get(c, c.name.lower().replace("_", " ")), tuple(int(v) for v in info.color))
        for c, info in CLASS_TABLE.items()
        if c != SemanticClass.ROBOT
    )


@dataclass
class Overlay:
    """What is drawn over a map, world frame (ENU), metres and radians.

    Attributes:
        pose2d: Robot ``(x, y, yaw)``.
        driven: ``[K, 2]`` the path driven so far.
        plan: ``[K, 2]`` the current plan.
        goal: ``(x, y)``.
    """

    pose2d: np.ndarray | None = None
    driven: np.ndarray | None = None
    plan: np.ndarray | None = None
    goal: np.ndarray | None = None


def _rgb(c) -> tuple[float, float, float]:
    return tuple(v / 255.0 for v in c)


def map_figure(
    image_xy: np.ndarray,
    grid: GridSpec,
    title: str,
    legend: tuple[tuple[str, tuple[int, int, int]], ...],
    overlay: Overlay | None = None,
    dpi: int = 100,
) -> bytes:
    """PNG bytes: ``image_xy`` (``[nx, ny, 3]`` uint8 on ``grid``) north up on world axes
    in metres, with ``title``, the colour ``legend``, a scale bar and the ``overlay``."""
    from matplotlib import patheffects
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Polygon
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    fig = Figure(figsize=(9.0, 6.6), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    (x0, y0), (x1, y1) = grid.lower[:2], grid.upper[:2]
    ax.imshow(raster_to_image(image_xy), extent=(x0, x1, y0, y1), interpolation="nearest")
    ax.set_title(title)
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    handles = [Patch(facecolor=_rgb(c), edgecolor="0.4", label=name) for name, c in legend]
    outline = [patheffects.withStroke(linewidth=3.2, foreground="black")]
    o = overlay or Overlay()
    if o.driven is not None and len(o.driven) > 1:
        d = np.asarray(o.driven, float)
        ax.plot(d[:, 0], d[:, 1], color=_rgb(DRIVEN_COLOR), lw=1.6, path_effects=outline, zorder=3)
        handles.append(
            Line2D(
                [], [], color=_rgb(DRIVEN_COLOR), lw=2, path_effects=outline, label="driven path"
            )
        )
    if o.plan is not None and len(o.plan) > 1:
        p = np.asarray(o.plan, float)
        ax.plot(p[:, 0], p[:, 1], color=_rgb(PLAN_COLOR), lw=1.6, ls="--", zorder=4)
        handles.append(Line2D([], [], color=_rgb(PLAN_COLOR), lw=2, ls="--", label="plan"))
    if o.goal is not None:
        g = np.asarray(o.goal, float).ravel()
        ax.plot(g[0], g[1], marker="*", ms=16, color=_rgb(GOAL_COLOR), mec="black", ls="", zorder=5)
        handles.append(
            Line2D(
                [], [], marker="*", ms=12, color=_rgb(GOAL_COLOR), mec="black", ls="", label="goal"
            )
        )
    if o.pose2d is not None:
        x, y, yaw = (float(v) for v in np.asarray(o.pose2d, float).ravel()[:3])
        size = max(0.012 * (x1 - x0), 0.6)
        body = np.array([[1.0, 0.0], [-0.6, 0.55], [-0.6, -0.55]]) * size
        c, s = np.cos(yaw), np.sin(yaw)
        tri = body @ np.array([[c, s], [-s, c]]) + [x, y]
        ax.add_patch(Polygon(tri, closed=True, fc=_rgb(ROBOT_COLOR), ec="black", lw=0.8, zorder=6))
        handles.append(Patch(facecolor=_rgb(ROBOT_COLOR), edgecolor="black", label="robot"))
    length = scale_bar_length(x1 - x0)
    ax.add_artist(
        AnchoredSizeBar(
            ax.transData,
            length,
            f"{length:g} m",
            "lower right",
            pad=0.5,
            color="white",
            frameon=True,
            size_vertical=(y1 - y0) / 150,
        )
    ).patch.set(facecolor="black", alpha=0.6)
    ax.legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False
    )
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def map_pngs(maps, out: Path, overlay: Overlay | None, where: str | None = None) -> list[Path]:
    """Write ``occupancy.png``, ``traversability.png`` and ``semantic_bev.png`` of ``maps``
    (``OnlineMaps`` or ``GroundTruthMaps``) into ``out``: title, legend, metre scale and
    ``overlay``; returns the paths. ``where`` names the maps' source in the titles."""
    from offroad.sim.semantics import color_lut

    grid = maps.grid
    prob = maps.occupancy()
    known = maps.known()
    occ = occupancy_grey(prob, known)
    cost, lethal, unknown = maps.traversability()
    if hasattr(maps, "mapper") and maps.mapper.semantics2d is not None:
        labels = np.asarray(maps.mapper.semantics2d.label)
    else:
        labels = maps.labels
    labels = np.where(labels < 0, 0, labels).astype(np.int64)
    if where is None:
        where = "online map" if not maps.privileged else "ground truth"
    figures = {
        "occupancy.png": (
            np.stack([occ] * 3, axis=-1),
            f"Occupancy probability ({where}, final)",
            OCCUPANCY_LEGEND,
        ),
        "traversability.png": (
            cost_colors(cost, lethal, unknown, known),
            f"Traversability cost ({where}, final)",
            TRAVERSABILITY_LEGEND,
        ),
        "semantic_bev.png": (
            colorize_labels(labels, color_lut()),
            f"Semantic classes, majority per cell ({where}, final)",
            class_legend(),
        ),
    }
    return [
        atomic_write_bytes(out / name, map_figure(image, grid, title, legend, overlay))
        for name, (image, title, legend) in figures.items()
    ]


def legend_strip(
    width: int, legend: tuple[tuple[str, tuple[int, int, int]], ...], title: str = ""
) -> np.ndarray:
    """``[H, width, 3]`` uint8: a title and a row of colour swatches, to put under
    animation frames (compose it once, stack it under every frame)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    dpi = 100
    ncol = max(1, min(len(legend), width // 190))
    rows = 1 + (len(legend) - 1) // ncol
    fig = Figure(figsize=(width / dpi, 0.12 + 0.2 * rows + (0.2 if title else 0.0)), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    handles = [Patch(facecolor=_rgb(c), edgecolor="0.4", label=n) for n, c in legend]
    fig.legend(
        handles=handles,
        loc="center",
        ncol=ncol,
        fontsize=7,
        frameon=False,
        title=title or None,
        title_fontsize=8,
        borderaxespad=0.0,
        borderpad=0.1,
        labelspacing=0.2,
    )
    canvas.draw()
    strip = np.asarray(canvas.buffer_rgba())[..., :3]
    if strip.shape[1] != width:  # rounding of the figure size in inches
        from PIL import Image

        strip = np.asarray(Image.fromarray(strip).resize((width, strip.shape[0])))
    return np.ascontiguousarray(strip)


def with_strip(frame: np.ndarray, strip: np.ndarray) -> np.ndarray:
    """``frame`` with ``strip`` (:func:`legend_strip`) stacked under its left part."""
    h, w = strip.shape[:2]
    out = np.full((frame.shape[0] + h, frame.shape[1], 3), 255, np.uint8)
    out[: frame.shape[0]] = frame[..., :3]
    out[frame.shape[0] :, :w] = strip
    return out


class EpisodeFrames:
    """An episode's animation: ``env.render()`` frames over a legend strip of the costmap
    colours, composed once; :meth:`gif` encodes them.

    Args:
        env: The ``OffRoadNavEnv`` (``render_mode="rgb_array"``); the first frame is
            taken now.
        title: The strip's title line.
    """

    def __init__(self, env, title: str) -> None:
        self.env = env
        first = env.render()
        self.strip = legend_strip(first.shape[1], cost_legend(), title)
        self.frames = [with_strip(first, self.strip)]

    def add(self) -> None:
        """Append the env's current frame."""
        self.frames.append(with_strip(self.env.render(), self.strip))

    def gif(self, frame_ms: float) -> bytes:
        """The frames as a looping GIF, ``frame_ms`` milliseconds each."""
        import imageio.v3 as iio

        buf = io.BytesIO()
        iio.imwrite(buf, np.stack(self.frames), extension=".gif", duration=frame_ms, loop=0)
        return buf.getvalue()


def dataset_frame_figure(sample: dict, title: str = "") -> bytes:
    """PNG of one dataset frame (an :class:`offroad.envs.dataset.OccupancyDataset`
    sample, project label space): the LiDAR points coloured by class beside the frame's
    ground-truth ORAD voxels (those its beams reached drawn solid, the rest faint), both
    in the ORAD window's axes, seen from behind and above the robot, with a legend."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    from offroad.mapping.semantic import (
        ORAD_FORWARD_MIN,
        ORAD_LATERAL_HALF,
        ORAD_RESOLUTION,
        ORAD_Z_MIN,
    )
    from offroad.sim.semantics import color_lut

    lut = color_lut().astype(float) / 255.0
    pts, sem = sample["points"], sample["semantic"].astype(np.int64)
    # sensor FLU -> the ORAD window's axes (right, forward, up); the sensor is about at
    # the window's origin (it sits above the base; the window is yaw-only)
    keep = (pts[:, 0] >= ORAD_FORWARD_MIN) & (pts[:, 0] < 50) & (np.abs(pts[:, 1]) < 25)
    p, s = pts[keep], sem[keep]
    gt = sample["gt_voxels"]
    seen = {tuple(v) for v in sample["gt_visible_voxels"][:, :3].tolist()}
    centre = gt[:, :3] + 0.5
    right = -ORAD_LATERAL_HALF + centre[:, 0] * ORAD_RESOLUTION
    fwd = ORAD_FORWARD_MIN + centre[:, 1] * ORAD_RESOLUTION
    up = ORAD_Z_MIN + centre[:, 2] * ORAD_RESOLUTION
    vis = np.array([tuple(v) in seen for v in gt[:, :3].tolist()], bool)
    fig = plt.figure(figsize=(15, 6.4))
    views = (
        ("LiDAR points, by class", None),
        ("ground-truth ORAD voxels (solid: reached by this frame's beams)", None),
    )
    axes = []
    for k, (name, _) in enumerate(views):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        ax.set_title(name, fontsize=11, y=1.04)
        ax.set_xlim(-25, 25)
        ax.set_ylim(0, 50)
        ax.set_zlim(-3, 5)
        ax.set_box_aspect((50, 50, 10), zoom=1.35)
        ax.view_init(elev=38, azim=-90)
        ax.set_xlabel("right [m]")
        ax.set_ylabel("forward [m]")
        ax.set_zlabel("up [m]")
        ax.set_zticks([-3, 0, 5])
        axes.append(ax)
    axes[0].scatter(-p[:, 1], p[:, 0], p[:, 2], c=lut[s], s=0.6, depthshade=False)
    labels = gt[:, 3].astype(np.int64)
    axes[1].scatter(
        right[~vis], fwd[~vis], up[~vis], c=lut[labels[~vis]], s=1.0, alpha=0.12,
        marker="s", depthshade=False,
    )  # fmt: skip
    axes[1].scatter(
        right[vis], fwd[vis], up[vis], c=lut[labels[vis]], s=3.0, marker="s", depthshade=False
    )
    present = sorted(set(np.unique(s).tolist()) | set(np.unique(labels).tolist()))
    handles = [
        Patch(color=_rgb(c), label=name)
        for (name, c), cid in zip(class_legend(), range(len(class_legend())), strict=True)
        if cid in present and cid != 0
    ]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), frameon=False, fontsize=11)
    if title:
        fig.suptitle(title, fontsize=12, y=0.985)
    fig.subplots_adjust(left=0.0, right=1.0, top=0.86, bottom=0.1, wspace=0.0)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()
