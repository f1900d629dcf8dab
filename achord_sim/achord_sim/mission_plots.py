"""
The mission report's plots, drawn from the raw logs with matplotlib's Agg backend (no display).

Each function takes rows as `run_log` describes them and a path, writes one PNG and returns
the path. Nothing here computes a figure the report quotes; that is `mission_metrics`.
"""

from __future__ import annotations

import pathlib
from typing import Any, Mapping, Sequence

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib import cm, colors  # noqa: E402

from achord_sim import mission_metrics as mm  # noqa: E402

Row = Mapping[str, Any]
SNR_NORM = colors.Normalize(vmin=0.0, vmax=40.0)
SNR_MAP = matplotlib.colormaps['viridis']
STRONG_DB = 20.0


def _t0(track: Sequence[Row]) -> float:
    return float(track[0]['t']) - float(track[0].get('t_s', 0.0)) if track else 0.0


def backlog(track: Sequence[Row], robots_log: Sequence[Row], robots: Sequence[str],
            path: pathlib.Path) -> pathlib.Path:
    """Plot backlog per robot over time; red where it had no route to the base, yellow weak."""
    t0 = _t0(track)
    series = mm.backlog_series(robots_log)
    fig, axes = plt.subplots(len(robots), 1, figsize=(9, 1.8 * len(robots) + 0.6),
                             sharex=True, squeeze=False)
    for ax, robot in zip(axes[:, 0], robots):
        for a, b in zip(track, track[1:]):
            route = a.get('routes', {}).get(robot, {})
            hops, snr = int(route.get('hops', 0)), route.get('snr_db')
            if hops == 0:
                ax.axvspan(a['t'] - t0, b['t'] - t0, color='tab:red', alpha=0.18, lw=0)
            elif snr is not None and snr < STRONG_DB:
                ax.axvspan(a['t'] - t0, b['t'] - t0, color='gold', alpha=0.18, lw=0)
        points = series.get(robot, [])
        ax.plot([t - t0 for t, _ in points], [b / 1000 for _, b in points], color='tab:blue')
        ax.set_ylabel(f'{robot}\nkB')
        ax.grid(alpha=0.3)
    axes[0, 0].set_title('Reliable backlog per robot (shaded: red no route to base, '
                         'yellow weak < 20 dB)')
    axes[-1, 0].set_xlabel('mission time (s)')
    return _save(fig, path)


def network_snapshots(track: Sequence[Row], path: pathlib.Path, *, count: int = 4
                      ) -> pathlib.Path:
    """Draw the mesh at `count` times: base, robots, radios, links coloured by SNR."""
    t0 = _t0(track)
    # The mission's first sample is everybody at the base: take the ends of equal parts.
    picks = [track[round((i + 1) * (len(track) - 1) / count)] for i in range(count)] \
        if track else []
    xs = [p[0] for r in track for p in list(r['positions'].values())
          + list(r.get('radios', {}).values())] + [0.0]
    ys = [p[1] for r in track for p in list(r['positions'].values())
          + list(r.get('radios', {}).values())] + [0.0]
    cols = 2 if len(picks) == 4 else max(1, len(picks))
    rows = max(1, -(-len(picks) // cols))
    aspect = (max(ys) - min(ys) + 10) / (max(xs) - min(xs) + 10)
    fig, axes = plt.subplots(rows, cols, figsize=(5.5 * cols + 1, (5.5 * aspect + 0.6) * rows),
                             squeeze=False)
    for ax, row in zip(axes.flat, picks):
        where = {str(row.get('base_id', 'base')): tuple(row.get('base', (0.0, 0.0)))}
        where.update({r: tuple(p) for r, p in row['positions'].items()})
        where.update({r: tuple(p) for r, p in row.get('radios', {}).items()})
        for a, b, snr in row.get('links', []):
            if a in where and b in where:
                ax.plot([where[a][0], where[b][0]], [where[a][1], where[b][1]],
                        color=SNR_MAP(SNR_NORM(snr)), lw=1.5, alpha=0.8)
        bx, by = row.get('base', (0.0, 0.0))
        ax.plot([bx], [by], 's', color='black', ms=9, label='base')
        for r, (x, y) in row['positions'].items():
            ax.plot([x], [y], 'o', color='tab:orange', ms=7)
            ax.annotate(r, (x, y), fontsize=7, xytext=(3, 3), textcoords='offset points')
        radios = list(row.get('radios', {}).values())
        if radios:
            ax.plot([p[0] for p in radios], [p[1] for p in radios], '^', color='tab:green',
                    ms=7, label='radio')
        ax.set_title(f't = {row["t"] - t0:.0f} s', fontsize=9)
        ax.set_xlim(min(xs) - 5, max(xs) + 5)
        ax.set_ylim(min(ys) - 5, max(ys) + 5)
        ax.set_aspect('equal')
        ax.grid(alpha=0.3)
    fig.colorbar(cm.ScalarMappable(norm=SNR_NORM, cmap=SNR_MAP), ax=list(axes.flat),
                 label='link SNR (dB)', shrink=0.8)
    return _save(fig, path, tight=False)


def connectivity_map(track: Sequence[Row], path: pathlib.Path) -> pathlib.Path:
    """Draw robot tracks coloured by the bottleneck SNR measured there (grey: no route)."""
    fig, ax = plt.subplots(figsize=(7, 6))
    xs, ys, snrs, nx, ny = [], [], [], [], []
    for row in track:
        for robot, (x, y) in row['positions'].items():
            route = row.get('routes', {}).get(robot, {})
            if int(route.get('hops', 0)) > 0 and route.get('snr_db') is not None:
                xs.append(x)
                ys.append(y)
                snrs.append(route['snr_db'])
            else:
                nx.append(x)
                ny.append(y)
    ax.scatter(nx, ny, s=6, color='lightgrey', label='no route to base')
    sc = ax.scatter(xs, ys, s=6, c=snrs, cmap=SNR_MAP, norm=SNR_NORM)
    if track:
        radios = track[-1].get('radios', {})
        if radios:
            ax.plot([p[0] for p in radios.values()], [p[1] for p in radios.values()], '^',
                    color='tab:green', ms=8, label='radio')
        bx, by = track[0].get('base', (0.0, 0.0))
        ax.plot([bx], [by], 's', color='black', ms=9, label='base')
    fig.colorbar(sc, ax=ax, label='bottleneck SNR to base (dB)')
    ax.set_title('Connectivity map: robot tracks coloured by bottleneck SNR')
    ax.set_aspect('equal', adjustable='datalim')
    ax.legend(loc='best', fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def rates(track: Sequence[Row], deliveries: Sequence[Row], path: pathlib.Path
          ) -> pathlib.Path:
    """Plot data rates at the base over 1 s windows: radio in, radio out, reports delivered."""
    t0 = _t0(track)
    fig, ax = plt.subplots(figsize=(9, 3.2))
    ts, rx, tx = [], [], []
    for a, b in zip(track, track[1:]):
        dt = float(b['t']) - float(a['t'])
        if dt > 0:
            ts.append(b['t'] - t0)
            rx.append((b['base_rx_bytes'] - a['base_rx_bytes']) * 8 / dt / 1e6)
            tx.append((b['base_tx_bytes'] - a['base_tx_bytes']) * 8 / dt / 1e6)
    ax.plot(ts, rx, label='radio robots -> base')
    ax.plot(ts, tx, label='radio base -> robots')
    windows = mm.delivered_rate_windows(deliveries)
    ax.plot([t - t0 for t, _ in windows], [r for _, r in windows], lw=0.8,
            label='reports delivered (uncompressed)')
    ax.set_xlabel('mission time (s)')
    ax.set_ylabel('Mbit/s')
    ax.set_title('Data rates at the base (1 s windows)')
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def backlog_after_reconnect(runs: Mapping[str, Sequence[Mapping[str, Any]]],
                            path: pathlib.Path) -> pathlib.Path:
    """Plot each run's backlog curves after every reconnect (thin) and their pointwise mean."""
    fig, ax = plt.subplots(figsize=(8, 4))
    palette = ['tab:red', 'tab:blue', 'tab:green', 'tab:purple']
    for colour, (name, events) in zip(palette, runs.items()):
        buckets: dict[int, list[int]] = {}
        for event in events:
            curve = event['curve']
            ax.plot([t for t, _ in curve], [b / 1000 for _, b in curve], color=colour,
                    alpha=0.25, lw=0.8)
            for t, b in curve:
                buckets.setdefault(int(round(t)), []).append(b)
        keys = sorted(buckets)
        ax.plot(keys, [sum(buckets[k]) / len(buckets[k]) / 1000 for k in keys], color=colour,
                lw=2.2, label=f'{name} ({len(events)} reconnects, mean)')
    ax.set_xlabel('seconds after the route to the base came back')
    ax.set_ylabel('robot backlog (kB)')
    ax.set_title('Backlog after reconnection')
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def _save(fig: Any, path: pathlib.Path, *, tight: bool = True) -> pathlib.Path:
    if tight:
        fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
