"""Figures of dia10-eval (matplotlib, Agg, PNG).

- summary: per scenario, one bar per variant: the minimum clearance (m; negative = overlap,
  the 0.15 m of claim (b) marked), the contact time (s) and the time back under 5 mm after
  the people left (s; the 2 s of claim (b) marked);
- clearance: one small panel per scenario, the true robot-people clearance over time of
  every variant.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt
import numpy as np

from ._plots import save_figure

COLOURS = {'none': 'tab:gray', 'paper': 'tab:blue', 'paper_escape': 'tab:orange',
           'full': 'tab:green', 'full_evade': 'tab:olive'}


def plot_summary(rows: Sequence[Mapping[str, Any]], variants: Sequence[str],
                 path: Path) -> Path:
    """Grouped bars per scenario: minimum clearance, contact time, time to recover."""
    scenarios = list(dict.fromkeys(r['scenario'] for r in rows))
    by = {(r['scenario'], r['variant']): r for r in rows}
    fig, axes = plt.subplots(3, 1, figsize=(max(8.0, 0.75 * len(scenarios) + 3), 9.5),
                             sharex=True)
    x = np.arange(len(scenarios))
    width = 0.8 / max(len(variants), 1)
    panels = (('min_clearance_m', 'minimum clearance (m)', 0.15),
              ('contact_time_s', 'contact time (s)', None),
              ('time_to_recover_s', 'back under 5 mm after leaving (s)', 2.0))
    for ax, (key, label, line) in zip(axes, panels, strict=True):
        for j, v in enumerate(variants):
            vals = []
            for s in scenarios:
                r = by.get((s, v))
                val = None if r is None else r[key]
                vals.append(np.nan if val is None else float(val))
            ax.bar(x + (j - 0.5 * (len(variants) - 1)) * width, vals, width,
                   label=v, color=COLOURS.get(v))
        ax.axhline(0.0, color='k', lw=0.8)
        if line is not None:
            ax.axhline(line, color='r', lw=0.8, ls='--')
        ax.set_ylabel(label)
        ax.grid(True, axis='y', alpha=0.3)
    axes[0].legend(fontsize=8, ncol=len(variants))
    axes[-1].set_xticks(x)
    axes[-1].set_xticklabels(scenarios, rotation=35, ha='right', fontsize=8)
    fig.suptitle('dia10-eval: the scenario suite under each variant')
    return save_figure(fig, path)


def plot_clearance(series: Mapping[tuple[str, str], Mapping[str, Sequence[float]]],
                   variants: Sequence[str], path: Path) -> Path:
    """One panel per scenario: clearance over time, one line per variant."""
    scenarios = list(dict.fromkeys(s for s, _ in series))
    cols = min(4, max(len(scenarios), 1))
    rows = math.ceil(len(scenarios) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 2.6 * rows), squeeze=False)
    for i, name in enumerate(scenarios):
        ax = axes[i // cols, i % cols]
        for v in variants:
            s = series.get((name, v))
            if s is None:
                continue
            c = np.asarray(s['clearance'], dtype=float)
            ax.plot(s['t'], np.where(np.isfinite(c), np.minimum(c, 1.0), np.nan), lw=0.9,
                    label=v, color=COLOURS.get(v))
        ax.axhline(0.0, color='k', lw=0.7)
        ax.axhline(0.15, color='r', lw=0.6, ls='--')
        ax.set_ylim(-0.15, 1.0)
        ax.set_title(name, fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=7)
    for j in range(len(scenarios), rows * cols):
        axes[j // cols, j % cols].axis('off')
    axes[0, 0].legend(fontsize=7)
    fig.supxlabel('t (s)')
    fig.supylabel('robot-people clearance (m, capped at 1)')
    return save_figure(fig, path)
