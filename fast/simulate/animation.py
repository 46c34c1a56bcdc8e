"""The GIF of one episode: the belief map, the true targets and the agent's path.

One panel per planner (the planners of an episode share its truth), one frame per
step plus the initial one.  Frame t shows the heat map of P(Y_i = 1) after step
t's update (frame 0: the prior), circles on the cells whose truth is 1 after step
t's transition (frame 0: the initial truth), the path x_0, ..., x_t of the agent
and its current cell.  Cells are row-major on a width x height grid
(cell = row * width + column).  Written with matplotlib's animation and the
Pillow writer.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter

from mabsense.fast.simulate.loop import belief_entropy
from mabsense.fast.simulate.summary import display_name

__all__ = ["write_gif"]


def _entropy(p: np.ndarray) -> float:
    return float(belief_entropy(p))


def _frames(rec: dict, steps: int) -> tuple[np.ndarray, np.ndarray, list[int], list[int]]:
    """(beliefs, truths, path, readings): frames 0..steps of one record, and z of each step."""
    beliefs = np.array([rec["prior"]] + [s["belief"] for s in rec["steps"][:steps]])
    truths = np.array([rec["initial_truth"]] + [s["truth"] for s in rec["steps"][:steps]])
    path = [rec["x0"]] + [s["action"] for s in rec["steps"][:steps]]
    return beliefs, truths, path, [s["z"] for s in rec["steps"][:steps]]


def write_gif(
    records: Sequence[dict], grid: tuple[int, int], path: str | Path, fps: int = 4
) -> Path:
    """Animate one episode of each record (module docstring) to the GIF ``path``.

    Raises ValueError for no records or a grid that does not match the cells.
    """
    if not records:
        raise ValueError("gif: no episode to draw")
    width, height = grid
    cells = len(records[0]["prior"])
    if width * height != cells:
        raise ValueError(f"gif: grid {width}x{height} does not have {cells} cells")
    steps = min(len(r["steps"]) for r in records)
    panels = [(display_name(r), *_frames(r, steps)) for r in records]
    n = len(panels)
    fig, axes = plt.subplots(1, n, figsize=(3.0 * n + 0.8, 3.5), squeeze=False, dpi=80)
    fig.subplots_adjust(left=0.06, right=1 - 0.9 / (3.0 * n + 0.8), top=0.82, bottom=0.08)
    artists = []
    for ax, (name, beliefs, truths, cells_path, readings) in zip(axes[0], panels, strict=True):
        image = ax.imshow(
            beliefs[0].reshape(height, width), vmin=0.0, vmax=1.0, cmap="viridis", origin="upper"
        )
        targets = ax.scatter([], [], s=120, facecolors="none", edgecolors="red", linewidths=1.5)
        (trail,) = ax.plot([], [], color="white", linewidth=1.5, alpha=0.8)
        (agent,) = ax.plot([], [], marker="s", markersize=9, color="white", markeredgecolor="k")
        ax.set_xticks(range(width))
        ax.set_yticks(range(height))
        ax.tick_params(labelsize=6)
        artists.append(
            (ax, name, beliefs, truths, cells_path, readings, image, targets, trail, agent)
        )
    bar = fig.add_axes((1 - 0.75 / (3.0 * n + 0.8), 0.12, 0.12 / (3.0 * n + 0.8), 0.66))
    fig.colorbar(artists[-1][6], cax=bar, label="P(Y_i = 1)")

    def draw(t: int) -> list:
        out = []
        for (
            ax,
            name,
            beliefs,
            truths,
            cells_path,
            readings,
            image,
            targets,
            trail,
            agent,
        ) in artists:
            image.set_data(beliefs[t].reshape(height, width))
            on = np.flatnonzero(truths[t])
            targets.set_offsets(
                np.column_stack([on % width, on // width]) if on.size else np.empty((0, 2))
            )
            xs = [c % width for c in cells_path[: t + 1]]
            ys = [c // width for c in cells_path[: t + 1]]
            trail.set_data(xs, ys)
            agent.set_data([xs[-1]], [ys[-1]])
            if t == 0:
                ax.set_title(f"{name}\nprior, H = {_entropy(beliefs[0]):.2f} nats", fontsize=8)
            else:
                ax.set_title(
                    f"{name}\nstep {t}: sensed {cells_path[t]}, z = {readings[t - 1]}, "
                    f"H = {_entropy(beliefs[t]):.2f}",
                    fontsize=8,
                )
            out += [image, targets, trail, agent]
        return out

    animation = FuncAnimation(fig, draw, frames=steps + 1, blit=False)
    path = Path(path)
    animation.save(path, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return path
