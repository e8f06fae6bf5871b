"""Judging a trained network against exact ground truth (``sandreg evaluate``)."""

from __future__ import annotations

import contextlib
import csv
import itertools
import math
import os
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sandreg import _json as strict_json
from sandreg._atomic import atomic_path
from sandreg.data.sample import Sample
from sandreg.geometry.regions import region_joins
from sandreg.models.pairs import at_least_straight


def path_coverage(
    region: NDArray[np.bool_], path: NDArray[np.float64], step: float = 0.25
) -> float:
    """Share of the polyline ``path`` (by length) inside the pixels where ``region`` is True."""
    pts = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(pts) < 2:
        pts = np.vstack([pts, pts])
    samples = []
    for a, b in itertools.pairwise(pts):
        n = max(1, int(np.ceil(np.hypot(*(b - a)) / step)))
        t = (np.arange(n) + 0.5) / n
        samples.append(a + t[:, None] * (b - a))
    s = np.vstack(samples)
    h, w = region.shape
    c = np.clip(np.floor(s[:, 0]).astype(int), 0, w - 1)
    r = np.clip(np.floor(s[:, 1]).astype(int), 0, h - 1)
    return float(region[r, c].mean())


def region_area(occupied: NDArray[np.bool_], region: NDArray[np.bool_]) -> float:
    """The share of the map's free pixels inside the region (what a region-guided planner
    samples from: a region that joins its goals by covering the map guides nothing)."""
    free = ~np.asarray(occupied, dtype=bool)
    n = int(free.sum())
    return float((region & free).sum() / n) if n else 0.0


def dice_iou(pred: NDArray[np.bool_], label: NDArray[np.bool_]) -> tuple[float, float]:
    inter = float(np.logical_and(pred, label).sum())
    total = float(pred.sum() + label.sum())
    union = float(np.logical_or(pred, label).sum())
    return (2 * inter / total if total else 1.0), (inter / union if union else 1.0)


@dataclass
class Evaluation:
    """Per-case results and the summary of one evaluation."""

    cases: list[dict[str, Any]] = field(default_factory=list)
    skipped: list[dict[str, Any]] = field(default_factory=list)
    seconds_per_pair: float = float("nan")
    seconds_per_pair_lengths: float = 0.0
    lengths: str = "regression"
    examples: list[tuple[Sample, NDArray[np.float64]]] = field(default_factory=list)

    def metrics(self) -> dict[str, Any]:
        pred = np.array([c["predicted"] for c in self.cases])
        exact = np.array([c["exact"] for c in self.cases])
        eucl = np.array([c["euclidean"] for c in self.cases])
        cov = np.array([c["coverage"] for c in self.cases])
        raw = np.array([c.get("network", c["predicted"]) for c in self.cases])
        rel = np.abs(pred - exact) / exact
        rel_e = np.abs(eucl - exact) / exact
        mse, mse_e = float(np.mean((pred - exact) ** 2)), float(np.mean((eucl - exact) ** 2))
        detour = exact / np.maximum(eucl, 1e-12)
        bins = {
            "<1.05": detour < 1.05,
            "1.05-1.5": (detour >= 1.05) & (detour <= 1.5),
            ">1.5": detour > 1.5,
        }
        families = sorted({str(c.get("family", "")) for c in self.cases})
        fam = np.array([str(c.get("family", "")) for c in self.cases])
        connected = np.array([bool(c.get("region_connected", False)) for c in self.cases])

        def group(mask: NDArray[np.bool_]) -> dict[str, Any]:
            if not mask.any():
                return {"n": 0, "median_rel_error": None, "mse_ratio_to_euclidean": None}
            m_e = float(np.mean((eucl[mask] - exact[mask]) ** 2))
            return {
                "n": int(mask.sum()),
                "median_rel_error": float(np.median(rel[mask])),
                "p90_rel_error": float(np.percentile(rel[mask], 90)),
                "mse_ratio_to_euclidean": float(np.mean((pred[mask] - exact[mask]) ** 2)) / m_e
                if m_e
                else None,
                "region_connected": float(connected[mask].mean()),
            }

        return {
            "n": len(self.cases),
            "median_rel_error": float(np.median(rel)),
            "mean_rel_error": float(np.mean(rel)),
            "p90_rel_error": float(np.percentile(rel, 90)),
            "p99_rel_error": float(np.percentile(rel, 99)),
            "region_connected": float(connected.mean()),
            "worse_than_straight_line": float(np.mean(rel > rel_e)),
            "by_detour": {k: group(v) for k, v in bins.items()},
            "by_family": {f: group(fam == f) for f in families},
            "mae": float(np.mean(np.abs(pred - exact))),
            "mse": mse,
            "mse_euclidean": mse_e,
            "mse_ratio_to_euclidean": mse / mse_e if mse_e else float("nan"),
            "mae_euclidean": float(np.mean(np.abs(eucl - exact))),
            "median_rel_error_euclidean": float(np.median(rel_e)),
            "median_rel_error_network": float(np.median(np.abs(raw - exact) / exact)),
            "below_straight_line": float(np.mean(raw < eucl)),
            "dice": float(np.mean([c["dice"] for c in self.cases])),
            "iou": float(np.mean([c["iou"] for c in self.cases])),
            "coverage": float(np.mean(cov)),
            "coverage_share_ge_0.9": float(np.mean(cov >= 0.9)),
            "area": float(np.mean([c.get("area", math.nan) for c in self.cases])),
            "lengths": self.lengths,
            "region_length_share": float(
                np.mean([bool(c.get("from_region", False)) for c in self.cases])
            )
            if self.cases
            else 0.0,
            "seconds_per_pair": self.seconds_per_pair,
            "seconds_per_pair_lengths": self.seconds_per_pair_lengths,
            "skipped": self.skipped,
            "units": "lengths in pixels of the original map",
        }


def evaluate_samples(
    predictor: Any,
    samples: Iterable[Sample],
    *,
    batch_size: int = 32,
    keep_examples: int = 16,
    lengths: str = "region",
) -> Evaluation:
    """Predict every sample and compare with its exact labels.

    ``lengths``: ``region`` judges the lengths the planner uses by default (a real path kept
    to the predicted region, :func:`sandreg.planners.lengths.region_lengths`), ``regression``
    the network's own (raised to the straight line).  Either way each case also records the
    network's own output (``network``).
    """
    from sandreg.planners.lengths import LENGTHS, region_lengths

    if lengths not in LENGTHS:
        raise ValueError(f"lengths must be one of {', '.join(LENGTHS.names())}, got {lengths!r}")
    ev = Evaluation(lengths=lengths)
    busy = geo_s = 0.0
    batch: list[Sample] = []

    def flush() -> None:
        nonlocal busy, geo_s
        t0 = time.perf_counter()
        if hasattr(predictor, "predict_samples"):  # a field predictor draws its own inputs
            regions, lengths_px = predictor.predict_samples(batch)
        else:
            regions, lengths_px = predictor.predict_images([s.image() for s in batch])
        busy += time.perf_counter() - t0
        for s, reg, length in zip(batch, regions, lengths_px):
            hard = reg >= 0.5
            dice, iou = dice_iou(hard, s.region)
            used = float(at_least_straight(np.array([length]), s.start[None], s.goal[None])[0])
            geo = math.nan
            if lengths == "region":
                t1 = time.perf_counter()
                pair = np.stack([s.start, s.goal])[None]
                geo = float(region_lengths(s.occupied, reg[None], pair)[0])
                geo_s += time.perf_counter() - t1
                if math.isfinite(geo):
                    used = geo
            ev.cases.append(
                {
                    "case": s.case,
                    "predicted": used / s.scale,  # what the planners use
                    "network": float(length / s.scale),  # the network's own output
                    "exact": float(s.source_length),
                    "euclidean": float(s.euclidean / s.scale),
                    "dice": dice,
                    "iou": iou,
                    "coverage": path_coverage(hard, s.path),
                    "area": region_area(s.occupied, hard),
                    "region_connected": region_joins(s.occupied, hard, s.start, s.goal),
                    "from_region": math.isfinite(geo),
                    "family": s.family,
                }
            )
            if len(ev.examples) < keep_examples:
                ev.examples.append((s, reg.astype(np.float64)))
        batch.clear()

    for s in samples:
        batch.append(s)
        if len(batch) == batch_size:
            flush()
    if batch:
        flush()
    ev.seconds_per_pair = busy / max(len(ev.cases), 1)
    ev.seconds_per_pair_lengths = geo_s / max(len(ev.cases), 1)
    return ev


def write_report(
    ev: Evaluation, out: str | os.PathLike[str], *, info: dict[str, Any]
) -> dict[str, Any]:
    """Write metrics.json, predictions.csv, the Fig. 7 scatter and the Fig. 6c grid."""
    from sandreg.plotting import save_length_scatter, save_sample_grid

    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    metrics = {**ev.metrics(), **info}
    pred = np.array([c["predicted"] for c in ev.cases])
    exact = np.array([c["exact"] for c in ev.cases])
    eucl = np.array([c["euclidean"] for c in ev.cases])
    # every file or none: all are written to temporary files, renamed only when all are done
    with contextlib.ExitStack() as stack:
        metrics_json = stack.enter_context(atomic_path(root / "metrics.json"))
        predictions_csv = stack.enter_context(atomic_path(root / "predictions.csv"))
        lengths_png = stack.enter_context(atomic_path(root / "lengths.png"))
        regions_png = (
            stack.enter_context(atomic_path(root / "regions.png")) if ev.examples else None
        )
        with open(metrics_json, "w") as fh:
            strict_json.dump(metrics, fh)
        with open(predictions_csv, "w", newline="") as fh:
            cols = [
                "case",
                "predicted",
                "network",
                "exact",
                "euclidean",
                "dice",
                "iou",
                "coverage",
                "area",
                "region_connected",
                "from_region",
                "family",
            ]
            w = csv.DictWriter(fh, fieldnames=cols)
            w.writeheader()
            for c in ev.cases:
                w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in c.items()})
        save_length_scatter(
            exact,
            pred,
            eucl,
            lengths_png,
            mse=metrics["mse"],
            mse_euclidean=metrics["mse_euclidean"],
        )
        if regions_png is not None:
            save_sample_grid(
                [s for s, _ in ev.examples],
                regions_png,
                predictions=[r for _, r in ev.examples],
            )
    return metrics
