"""Plots of an experiment's metric against each swept parameter."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .spec import Experiment  # noqa: E402


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def plot_results(
    exp: Experiment, rows: list[dict[str, Any]], fig_dir: Path
) -> list[str]:
    """One PNG per plot spec: y against x, a line per sequence (and per `hue` value)."""
    fig_dir.mkdir(parents=True, exist_ok=True)
    names = []
    done = [r for r in rows if r.get("status") == "done"]
    for spec in exp.plots:
        x, y, hue = spec["x"], spec["y"], spec.get("hue")
        groups: dict[tuple, list[tuple[Any, float]]] = {}
        for r in done:
            if r.get(y) is None or r.get(x) is None:
                continue
            key: tuple[str, ...] = (
                ("all sequences",) if x == "sequence" else (r["sequence"],)
            )
            key += (f"{hue}={r.get(hue)}",) if hue else ()
            groups.setdefault(key, []).append((r[x], float(r[y])))
        fig, ax = plt.subplots(figsize=(7.5, 4.5))
        numeric = all(_is_number(v) for pts in groups.values() for v, _ in pts)
        categories = sorted({str(v) for pts in groups.values() for v, _ in pts})
        for key, pts in sorted(groups.items()):
            pts.sort(key=lambda p: p[0] if numeric else categories.index(str(p[0])))
            xs = [p[0] if numeric else categories.index(str(p[0])) for p in pts]
            ax.plot(xs, [p[1] for p in pts], "o-", label=", ".join(key))
        if numeric and groups:
            values = [v for pts in groups.values() for v, _ in pts if v > 0]
            if values and max(values) / min(values) > 10:
                ax.set_xscale("log")
        elif groups:
            ax.set_xticks(range(len(categories)), categories, rotation=20)
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_title(f"{exp.name}: {y} vs {x}")
        ax.grid(alpha=0.3, which="both")
        if groups:
            ax.legend(fontsize=8)
        fig.tight_layout()
        by = f"_by_{hue.replace('.', '_')}" if hue else ""
        name = f"{y.replace('.', '_')}_vs_{x.replace('.', '_')}{by}.png"
        fig.savefig(fig_dir / name, dpi=110)
        plt.close(fig)
        names.append(name)
    return names
