"""What ``fgcs simulate`` writes: the per-drone CSV and the printed summary; and how every
file the simulator's commands write gets there whole (``replacing``)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from sim.simulator import LOG_FIELDS, Result

CSV_COLUMNS = ("t_s", "drone", *LOG_FIELDS)


@contextmanager
def replacing(path: str | Path) -> Iterator[Path]:
    """A sibling of ``path`` to write, renamed onto it once the block ends: a reader sees the
    old file or the new one, never half of one, and a write cut short (Ctrl-C, a full disk)
    leaves the old file as it was and no part file behind (a killed process leaves one, named
    with a leading dot, which no reader's pattern matches). The part keeps the suffix, which
    writers that pick a format by it read (matplotlib's png, numpy's .gz)."""
    path = Path(path)
    part = path.with_name(f".{path.stem}.part{path.suffix}")
    try:
        yield part
        os.replace(part, path)
    except BaseException:
        part.unlink(missing_ok=True)
        raise


def write_csv(res: Result, path: str | Path) -> int:
    """One row per drone per logged step, SI units; returns the number of rows written (the
    file appears whole: ``replacing``)."""
    n_t, n = res.logs["x"].shape
    cols = [np.repeat(res.t_s, n), np.tile(np.asarray(res.ids, float), n_t)]
    cols += [res.logs[name].reshape(-1) for name in LOG_FIELDS]
    table = np.column_stack(cols)
    fmt = ["%.6f", "%d"] + ["%.12g"] * len(LOG_FIELDS)  # 1e-7 m at 100 km
    with replacing(path) as part:
        np.savetxt(part, table, delimiter=",", header=",".join(CSV_COLUMNS), comments="",
                   fmt=fmt)
    return table.shape[0]


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a CSV written by ``write_csv`` back as columns (for checks and reports)."""
    data = np.genfromtxt(path, delimiter=",", names=True)
    return {name: np.asarray(data[name]) for name in data.dtype.names}


def format_summary(name: str, seed: int, s: dict) -> str:
    conv = s["converged_below_1m_at_s"]
    conv_txt = (f"{conv:.2f} s" if conv is not None
                else f"not within {s['duration_s']:.0f} s")
    gaps = ", ".join(f"{k}: {v:.3f}" for k, v in s["final_gaps_m"].items())
    lines = [
        f"scenario {name}  seed {seed}  drones {s['drones']}  simulated {s['duration_s']:.1f} s",
        f"  all neighbour gaps |x_bar_i - x_bar_j| < 1 m for good after: {conv_txt}",
        f"  final largest gap: {s['final_max_gap_m']:.3f} m",
        f"  final gaps [m]: {gaps}" if gaps else "  no edges",
        f"  max |omega| commanded: {s['max_abs_omega_radps']:.3f} rad/s",
        f"  time at the plant's omega limit: {s['omega_saturated_s_per_drone']:.2f} s per drone,"
        f" {s['omega_saturated_any_s']:.2f} s with any drone",
    ]
    return "\n".join(lines)
