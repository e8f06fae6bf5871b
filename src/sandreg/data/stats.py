"""Summary statistics of a dataset folder."""

from __future__ import annotations

import collections
from typing import Any

import numpy as np

from sandreg.data.store import SPLITS, Dataset


def dataset_stats(ds: Dataset) -> dict[str, Any]:
    """Counts per family and split, and the length / detour / RRT*-ratio distributions."""
    a = ds.arrays(["family", "length", "start", "goal", "source_length", "reference_cost"])
    n = len(ds)
    euclid = np.hypot(*(a["goal"] - a["start"]).T)
    detour = a["length"] / np.maximum(euclid, 1e-12)
    splits = [SPLITS[int(c)] for c in ds.split_codes()]
    per: dict[str, dict[str, int]] = collections.defaultdict(lambda: dict.fromkeys(SPLITS, 0))
    for fam, sp in zip(a["family"], splits):
        per[str(fam)][sp] += 1

    def pct(v: np.ndarray) -> dict[str, float]:
        q = np.percentile(v, [0, 10, 25, 50, 75, 90, 100])
        keys = ("min", "p10", "p25", "median", "p75", "p90", "max")
        return {k: round(float(x), 4) for k, x in zip(keys, q)}

    out: dict[str, Any] = {
        "n": n,
        "families": {f: dict(v) for f, v in sorted(per.items())},
        "splits": {s: splits.count(s) for s in SPLITS},
        "length_px": pct(a["length"]),
        "euclidean_px": pct(euclid),
        "detour": pct(detour),
        "detour_share": {
            ">1.05": round(float(np.mean(detour > 1.05)), 4),
            ">1.2": round(float(np.mean(detour > 1.2)), 4),
            ">1.5": round(float(np.mean(detour > 1.5)), 4),
        },
    }
    ref = a["reference_cost"]
    has_ref = np.isfinite(ref)
    if has_ref.any():
        ratio = ref[has_ref] / a["source_length"][has_ref]
        out["reference_over_exact"] = {
            **pct(ratio),
            "mean": round(float(ratio.mean()), 4),
            "share_below_1": round(float(np.mean(ratio < 1)), 4),
            "share_above_1.05": round(float(np.mean(ratio > 1.05)), 4),
        }
    out["_arrays"] = {"length": a["length"], "detour": detour}
    return out
