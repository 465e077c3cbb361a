"""Figures shared by the probes: curves over checkpoints with each run's reward switches marked, atomic PNG writes."""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from tolman.agents.rundir.files import save_figure as _save_figure  # noqa: E402
from tolman.probes.loader import Transition  # noqa: E402

__all__ = ["Series", "colours", "curve_figure", "mark_transitions", "panel_title", "plot_choice", "save_figure"]

#: Small PNGs for the README (< 200 KB each).
DPI = 90


@dataclass(frozen=True)
class Series:
    """One run's curve: ``label``, x = checkpoint steps, y = values, and the run's reward switches."""

    label: str
    steps: Sequence[float]
    values: Sequence[float]
    transitions: Sequence[Transition] = ()


def panel_title(label: str, width: int = 34) -> str:
    """A run label for a narrow panel: ``{env}__{kwargs}__{schedule}__s{seed}`` broken at its ``__`` parts into
    lines of at most ``width`` characters, since side-by-side panels' one-line titles run into each other."""
    return "\n".join(textwrap.wrap(label.replace("__", " · "), width, break_long_words=False))


def colours() -> list[str]:
    return list(plt.rcParams["axes.prop_cycle"].by_key()["color"]) * 4


def save_figure(fig: Any, path: Path, dpi: int = DPI) -> Path:
    """Write ``fig`` as PNG atomically and close it (:func:`tolman.agents.rundir.files.save_figure` at the probes'
    :data:`DPI`)."""
    return _save_figure(fig, path, dpi=dpi)


def mark_transitions(ax: Any, transitions: Sequence[Transition], colour: str = "0.3", label: str | None = None) -> None:
    """A dashed line at each scheduled switch step, and a band from the first to the last env's actual switch."""
    for i, tr in enumerate(transitions):
        ax.axvline(tr.nominal, color=colour, linestyle="--", linewidth=1.1, alpha=0.8,
                   label=(label or f"switch to {tr.mode}") if i == 0 else None)
        if tr.last > tr.first:
            ax.axvspan(tr.first, tr.last, color=colour, alpha=0.12, linewidth=0)


def curve_figure(series: Sequence[Series], ylabel: str, title: str, path: Path, *, ylim: tuple[float, float] | None
                 = None, reference: tuple[str, float] | None = None) -> Path:
    """One line per run over checkpoint steps, each run's switches in its own colour."""
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for s, colour in zip(series, colours(), strict=False):
        ax.plot(s.steps, s.values, marker="o", markersize=3.5, color=colour, label=s.label)
        mark_transitions(ax, s.transitions, colour, f"{s.label}: switch" if len(series) > 1 else None)
    if reference is not None:
        ax.axhline(reference[1], color="0.4", linestyle=":", linewidth=1.2, label=reference[0])
    ax.set_xlabel("env steps (checkpoint)")
    ax.set_ylabel(ylabel)
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_choice(path: Path, summary: Sequence[dict[str, Any]], envs: dict[str, Any], labellers: dict[str, Any],
                title: str) -> Path:
    """``tolman probe choice``'s figure: the last checkpoint's share of each first choice per condition with its
    exact 95 % CI (chance dashed; the map's prediction green, the habit's orange), and the top-down map of the
    first condition with every option labelled where it leads."""
    from tolman.probes.choice import PIXELS_PER_CELL, option_anchors

    last = max(int(r["step"]) for r in summary)
    conditions = list(envs)
    fig, axes = plt.subplots(1, len(conditions) + 1, figsize=(3.4 * len(conditions) + 3.6, 3.6), squeeze=False)
    for ax, condition in zip(axes[0], conditions, strict=False):
        rows = [r for r in summary if int(r["step"]) == last and r["condition"] == condition
                and r["option"] not in ("none", "map", "response")]
        preds = {r["option"]: r["prediction"] for r in summary if int(r["step"]) == last
                 and r["condition"] == condition and r["option"] in ("map", "response")}
        shares = [float(r["share"]) if r["share"] != "" else 0.0 for r in rows]
        lows = [s - float(r["ci_low"]) if r["ci_low"] != "" else 0.0 for s, r in zip(shares, rows, strict=True)]
        highs = [float(r["ci_high"]) - s if r["ci_high"] != "" else 0.0 for s, r in zip(shares, rows, strict=True)]
        colour = ["tab:green" if r["option"] in preds.get("map", "").split("/") else
                  "tab:orange" if r["option"] in preds.get("response", "").split("/") else "0.6" for r in rows]
        ax.bar(range(len(rows)), shares, yerr=[lows, highs], color=colour, capsize=3)
        ax.set_xticks(range(len(rows)), [r["option"] for r in rows], fontsize=7)
        if rows and rows[0]["chance"] != "":
            ax.axhline(float(rows[0]["chance"]), color="0.3", linestyle="--", linewidth=1, label="chance")
        n = rows[0]["n"] if rows else 0
        ax.set_ylim(0, 1.02)
        ax.set_title(f"{condition} (n={n})\ngreen: map, orange: habit", fontsize=8)
        ax.set_ylabel("share of first choices")
        ax.legend(fontsize=6, loc="upper left")
    env = envs[conditions[0]]
    base = env.unwrapped
    picture = base.top_down_map.base(PIXELS_PER_CELL)
    ax = axes[0][-1]
    ax.imshow(picture)
    for label, (x, y) in option_anchors(env, labellers[conditions[0]]).items():
        col, row = base.top_down_map.to_pixel(np.array([x]), np.array([y]), PIXELS_PER_CELL)
        ax.text(float(col[0]), float(row[0]), label, fontsize=8, color="black", ha="center", va="center",
                bbox={"boxstyle": "round,pad=0.2", "facecolor": "white", "alpha": 0.85, "linewidth": 0.5})
    ax.set_title(f"options ({conditions[0]})", fontsize=8)
    ax.set_xticks([])
    ax.set_yticks([])
    fig.suptitle(f"{title}, step {last}", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)
