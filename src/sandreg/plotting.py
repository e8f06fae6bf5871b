"""Pictures: a tour on its map (Pillow), and datasets and benchmarks (matplotlib, off-screen).

Planners never plot; they return data, and these functions draw it.
"""

from __future__ import annotations

import itertools
import os
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from sandreg._atomic import atomic_path
from sandreg.maps.occupancy import OccupancyMap
from sandreg.planners.base import TourResult

if TYPE_CHECKING:
    from sandreg.planners.fleet import FleetResult


def _subplots(*args: Any, **kwargs: Any) -> tuple[Any, Any]:
    """A figure on the Agg canvas and its axes, without pyplot (quicker to import, and no
    global figure state to leak)."""
    from sandreg._extras import require

    require("matplotlib", "this figure")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figsize = kwargs.pop("figsize", None)
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(*args, **kwargs)


def _save(fig: Any, path: str | os.PathLike[str], *, dpi: int) -> None:
    """Lay out and write the PNG atomically."""
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")


def draw_map(ax: Any, occupancy: OccupancyMap) -> None:
    """Obstacles black, free white, in the pixel frame (origin top-left, y down)."""
    h, w = occupancy.shape
    ax.imshow(
        np.where(occupancy.occupied, 0.0, 1.0),
        cmap="gray",
        vmin=0,
        vmax=1,
        extent=(0, w, h, 0),
        interpolation="nearest",
    )
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_xticks([])
    ax.set_yticks([])


ROUTE_COLOURS = [(255, 127, 14), (31, 119, 180), (44, 160, 44), (148, 103, 189), (140, 86, 75)]
"""One colour per robot's route (the first: a single tour's)."""


def save_tour_image(
    occupancy: OccupancyMap,
    result: TourResult | FleetResult,
    path: str | os.PathLike[str],
    *,
    title: str | None = None,
    max_side: int = 900,
) -> None:
    """Write a PNG of the map, the numbered goals and the path (atomically).

    Drawn with Pillow alone (matplotlib's import would be much of a small plan's wait): obstacles
    black, free white, unknown grey; each leg's predicted region tinted under the path; the
    path orange (several robots: a colour per route), legs that needed a fallback dashed
    magenta; goals red with their numbers; a route's start, end or depot a square marked
    S, E or D.  Maps with unknown space are cropped to the known part and the goals.
    """
    from sandreg.planners.fleet import FleetResult

    if isinstance(result, FleetResult):
        routes = [r for r in result.routes if r is not None]
        tracks = [
            (r.path, ROUTE_COLOURS[k % len(ROUTE_COLOURS)], r)
            for k, r in enumerate(result.routes)
            if r is not None
        ]
        anchors = [("D", result.depot)]
        regions = [x for r in routes if r.learned is not None for x in r.learned.leg_regions]
        if title is None:
            status = f"makespan {result.makespan:.1f} px" if result.success else "FAILED"
            title = f"{result.planner}: {len(result.routes)} robots, {status}"
        goals = result.goals
    else:
        tracks = [(result.path, ROUTE_COLOURS[0], result)]
        start, end = result.route_points()
        closed = result.ends is None or result.ends.closed
        anchors = [] if start is None else [("S", start)]
        if end is not None and not closed:
            anchors.append(("E", end))
        regions = result.learned.leg_regions if result.learned is not None else []
        goals = result.goals[: result.n_goals]
        if title is None:
            status = f"cost {result.cost:.1f} px" if result.success else "FAILED"
            name = result.planner + (f" ({result.variant})" if result.variant else "")
            title = f"{name}: {status}, order {'-'.join(map(str, result.order))}"
            if result.fallback_legs:
                title += f"; {len(result.fallback_legs)} fallback legs (dashed)"
    _draw(occupancy, tracks, goals, anchors, regions, title, path, max_side)


def _draw(
    occupancy: OccupancyMap,
    tracks: list[tuple[NDArray[np.float64], tuple[int, int, int], TourResult]],
    goals: NDArray[np.float64],
    anchors: list[tuple[str, NDArray[np.float64]]],
    regions: list[tuple[int, int, NDArray[np.bool_]]],
    title: str,
    path: str | os.PathLike[str],
    max_side: int,
) -> None:
    from PIL import Image, ImageDraw

    h, w = occupancy.shape
    grey = np.where(occupancy.occupied, 0, 255).astype(np.uint8)
    rgb = np.repeat(grey[..., None], 3, axis=2).astype(np.float64)
    if occupancy.unknown is not None:
        rgb[occupancy.unknown] = 170.0
    palette = [(31, 120, 180), (44, 160, 44), (148, 103, 189), (140, 86, 75)]
    free = occupancy.free
    for k, (_, _, region) in enumerate(regions):
        mask = np.asarray(region, dtype=bool) & free
        rgb[mask] = 0.7 * rgb[mask] + 0.3 * np.array(palette[k % len(palette)])
    points = np.vstack([goals, *[q[None] for _, q in anchors]])
    x0, y0, x1, y1 = 0.0, 0.0, float(w), float(h)
    if occupancy.unknown is not None and (~occupancy.unknown).any():
        rows, cols = np.nonzero(~occupancy.unknown)
        pad = 0.02 * max(h, w)
        xs = np.concatenate([cols, cols + 1, points[:, 0]])
        ys = np.concatenate([rows, rows + 1, points[:, 1]])
        x0, y0 = max(0.0, xs.min() - pad), max(0.0, ys.min() - pad)
        x1, y1 = min(float(w), xs.max() + pad), min(float(h), ys.max() + pad)
    c0, r0, c1, r1 = int(x0), int(y0), int(np.ceil(x1)), int(np.ceil(y1))
    scale = max(1.0, min(4.0, max_side / max(c1 - c0, r1 - r0)))
    size = (max(1, round((c1 - c0) * scale)), max(1, round((r1 - r0) * scale)))
    band = 18
    canvas = Image.new("RGB", (size[0], size[1] + band), "white")
    crop = Image.fromarray(rgb[r0:r1, c0:c1].round().astype(np.uint8))
    canvas.paste(crop.resize(size, Image.Resampling.NEAREST), (0, band))
    draw = ImageDraw.Draw(canvas)

    def px(points: NDArray[np.float64]) -> list[tuple[float, float]]:
        return [((x - c0) * scale, (y - r0) * scale + band) for x, y in points]

    lw = max(2, round(scale * 0.8))
    for line, colour, result in tracks:
        if len(line):
            draw.line(px(line), fill=colour, width=lw, joint="curve")
        flagged = {(r.start, r.end) for r in result.fallback_legs}
        for (a, b), leg in zip(itertools.pairwise(result.order), result.legs, strict=False):
            if (a, b) in flagged and len(leg) > 1:
                _dashed(draw, px(leg), lw + 1)
    rad = max(4.0, 2.5 * scale)
    for k, (x, y) in enumerate(px(goals)):
        draw.ellipse([x - rad, y - rad, x + rad, y + rad], fill=(214, 39, 40), outline="white")
        draw.text((x + rad + 1, y - rad - 2), str(k), fill=(31, 119, 180))
    for label, q in anchors:
        (x, y) = px(q[None])[0]
        r = rad * 1.3
        draw.rectangle([x - r, y - r, x + r, y + r], fill=(0, 0, 0), outline="white")
        draw.text((x - r / 2, y - r), label, fill="white")
    draw.text((4, 3), title, fill="black")
    with atomic_path(path, suffix=".png") as tmp:
        canvas.save(tmp, format="PNG")


def _dashed(draw: Any, pts: list[tuple[float, float]], width: int) -> None:
    """A dashed magenta polyline: every other piece of 6 px."""
    for p, q in itertools.pairwise(pts):
        n = max(1, int(np.hypot(q[0] - p[0], q[1] - p[1]) // 6))
        for k in range(0, n, 2):
            t0, t1 = k / n, min(1.0, (k + 1) / n)
            draw.line(
                [
                    (p[0] + (q[0] - p[0]) * t0, p[1] + (q[1] - p[1]) * t0),
                    (p[0] + (q[0] - p[0]) * t1, p[1] + (q[1] - p[1]) * t1),
                ],
                fill=(255, 0, 255),
                width=width,
            )


def save_sample_grid(
    samples: list[Any],
    path: str | os.PathLike[str],
    *,
    predictions: list[NDArray[np.float64]] | None = None,
    columns: int = 8,
    dpi: int = 110,
) -> None:
    """Paper Fig. 6: inputs (a), labelled regions (b) and, if given, predicted regions (c).

    Each sample takes one column block: its RGB input above its label (and prediction).
    """
    rows_per = 2 if predictions is None else 3
    n = len(samples)
    cols = min(columns, n)
    blocks = (n + cols - 1) // cols
    fig, axs = _subplots(
        blocks * rows_per, cols, figsize=(1.6 * cols, 1.6 * blocks * rows_per), squeeze=False
    )
    for ax in axs.ravel():
        ax.axis("off")
    for k, s in enumerate(samples):
        b, c = divmod(k, cols)
        axs[b * rows_per, c].imshow(np.moveaxis(s.image(), 0, -1), interpolation="nearest")
        axs[b * rows_per, c].set_title(f"{s.family} {s.length:.0f}px", fontsize=6)
        axs[b * rows_per + 1, c].imshow(s.region, cmap="gray", interpolation="nearest")
        if predictions is not None:
            axs[b * rows_per + 2, c].imshow(np.moveaxis(s.image(), 0, -1), interpolation="nearest")
            rgba = np.zeros((*predictions[k].shape, 4))
            rgba[..., 0] = 0.6
            rgba[..., 3] = np.clip(predictions[k], 0, 1) * 0.8
            axs[b * rows_per + 2, c].imshow(rgba, interpolation="nearest")
    _save(fig, path, dpi=dpi)


def save_histogram(
    values: NDArray[np.float64],
    path: str | os.PathLike[str],
    *,
    title: str,
    xlabel: str,
    bins: int = 50,
) -> None:
    fig, ax = _subplots(figsize=(5, 3.2))
    ax.hist(values, bins=bins, color="tab:blue", alpha=0.85)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("samples")
    _save(fig, path, dpi=110)


def save_length_scatter(
    exact: NDArray[np.float64],
    predicted: NDArray[np.float64],
    euclidean: NDArray[np.float64],
    path: str | os.PathLike[str],
    *,
    mse: float,
    mse_euclidean: float,
) -> None:
    """Paper Fig. 7: estimated against true length, with the y = x line."""
    fig, ax = _subplots(figsize=(5, 5))
    ax.scatter(
        exact,
        euclidean,
        s=4,
        alpha=0.35,
        c="tab:gray",
        label=f"straight line (MSE {mse_euclidean:.1f})",
    )
    ax.scatter(exact, predicted, s=4, alpha=0.5, c="tab:red", label=f"S&Reg (MSE {mse:.1f})")
    hi = float(max(exact.max(), predicted.max(), euclidean.max())) * 1.05
    ax.plot([0, hi], [0, hi], "k-", lw=1, label="y = x")
    ax.set_xlim(0, hi)
    ax.set_ylim(0, hi)
    ax.set_xlabel("exact length (px)")
    ax.set_ylabel("estimated length (px)")
    ax.legend(fontsize=8, loc="upper left")
    _save(fig, path, dpi=120)


def save_bench_boxes(
    path: str | os.PathLike[str],
    data: dict[str, dict[str, list[float]]],
    failures: dict[str, dict[str, int]],
    *,
    ylabel: str,
    reference: dict[str, float] | None = None,
) -> None:
    """Box plots per scenario (one panel each) and algorithm; failed runs counted under
    each box, the exact optimum (``reference``) as a dashed line (paper Figs. 10, 11)."""
    scenarios = list(data)
    fig, axs = _subplots(1, len(scenarios), figsize=(4.2 * len(scenarios), 4), squeeze=False)
    for ax, s in zip(axs[0], scenarios):
        labels = list(data[s])
        values = [data[s][a] if data[s][a] else [np.nan] for a in labels]
        ax.boxplot(values, showfliers=True)
        ax.set_xticks(range(1, len(labels) + 1))
        ax.set_xticklabels(
            [f"{a}\n{failures[s][a]} failed" if failures[s][a] else a for a in labels],
            rotation=30,
            ha="right",
            fontsize=7,
        )
        if reference is not None:
            ax.axhline(reference[s], ls="--", color="k", lw=1, label="exact optimum")
            ax.legend(fontsize=7)
        ax.set_title(s, fontsize=9)
        ax.set_ylabel(ylabel)
    _save(fig, path, dpi=110)


def save_bench_sweep(path: str | os.PathLike[str], series: dict[str, list[dict[str, Any]]]) -> None:
    """Cost / optimum and time against the number of goals, medians with IQR bands; goal
    counts with failed runs are marked with their count (paper Fig. 12)."""
    fig, (ac, at) = _subplots(1, 2, figsize=(10, 4))
    for name, pts in series.items():
        x = np.array([p["goals"] for p in pts], dtype=float)
        for ax, key in ((ac, "cost"), (at, "time")):
            med = np.array([np.nan if p[key]["median"] is None else p[key]["median"] for p in pts])
            q1 = np.array([np.nan if p[key]["q1"] is None else p[key]["q1"] for p in pts])
            q3 = np.array([np.nan if p[key]["q3"] is None else p[key]["q3"] for p in pts])
            (line,) = ax.plot(x, med, "-o", ms=3, label=name)
            ax.fill_between(x, q1, q3, color=line.get_color(), alpha=0.18)
        for p in pts:
            if p["failures"]:
                ac.annotate(
                    f"{p['failures']}/{p['runs']} failed",
                    (p["goals"], 1.0),
                    fontsize=6,
                    rotation=90,
                    va="bottom",
                )
    ac.set_ylabel("tour cost / exact optimum (successful runs)")
    at.set_ylabel("time (s)")
    at.set_yscale("log")
    for ax in (ac, at):
        ax.set_xlabel("goals")
        ax.legend(fontsize=7)
    _save(fig, path, dpi=110)


def save_bench_paths(
    path: str | os.PathLike[str],
    rows: dict[
        str, tuple[OccupancyMap, NDArray[np.float64], dict[str, NDArray[np.float64] | None]]
    ],
) -> None:
    """One closed path per algorithm (columns) and scenario (rows) (paper Fig. 9)."""
    cols = max(len(r[2]) for r in rows.values())
    fig, axs = _subplots(len(rows), cols, figsize=(2.6 * cols, 2.7 * len(rows)), squeeze=False)
    for i, (scenario, (occupancy, goals, paths)) in enumerate(rows.items()):
        for j, (name, p) in enumerate(paths.items()):
            ax = axs[i, j]
            draw_map(ax, occupancy)
            if p is not None and len(p):
                ax.plot(p[:, 0], p[:, 1], "-", color="tab:orange", lw=1.2)
                title = (
                    f"{name}\n{scenario}: {float(np.sum(np.hypot(*np.diff(p, axis=0).T))):.0f} px"
                )
            else:
                title = f"{name}\n{scenario}: failed"
            ax.scatter(goals[:, 0], goals[:, 1], s=12, c="tab:red", zorder=5)
            ax.set_title(title, fontsize=7)
    _save(fig, path, dpi=100)
