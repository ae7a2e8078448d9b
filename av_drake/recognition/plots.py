"""Plots of one recognition run, like the paper's figures, and a recognizer's recognizability
over the viewsphere (matplotlib, Agg backend, PNG files)."""

from pathlib import Path

import numpy as np

from av_drake.experiment_common import pyplot


def plot_recognition_run(out_dir, trajectory, summary, class_names) -> list:
    """Write ``probability.png`` (Fig. 7b) and ``objective_velocity.png`` (Fig. 15).

    ``trajectory`` : (N, 15) array with the columns of ``av_drake.recognition.loop.TRAJECTORY_COLUMNS``.
    """
    plt = pyplot()
    out = Path(out_dir)
    t = trajectory[:, 0]
    paths = []
    # A run that ended at its first sample (t = 0) has one point: a line alone would draw nothing.
    dot = {"marker": "o"} if len(t) < 2 else {}

    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.plot(t, trajectory[:, 14], label=f"p(true = {summary.get('true_class')})", **dot)
    ax.plot(t, trajectory[:, 13], "--", label="p(most probable class)", **dot)
    ax.axhline(0.95, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("probability")
    ax.set_ylim(0, 1.02)
    ax.set_title(f"{summary.get('object')}: {summary.get('optimizer')}")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    paths.append(out / "probability.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 4.5), sharex=True)
    a1.plot(t, trajectory[:, 8], label="objective f", **dot)
    a1.plot(t, trajectory[:, 9], "--", label="success value f_g", **dot)
    a1.set_ylabel("value")
    a1.legend(fontsize=8)
    a2.step(t, trajectory[:, 10], where="post", label="u_x", **dot)
    a2.step(t, trajectory[:, 11], where="post", label="u_y", **dot)
    a2.set_ylabel("velocity ref. (m/s)")
    a2.set_xlabel("time (s)")
    a2.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out / "objective_velocity.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def plot_recognizability(path, names, correct, elevation_range_deg, per_class_accuracy) -> Path:
    """Write a PNG with one panel per object: P(correct class) over azimuth and elevation.

    Parameters
    ----------
    path : path of the PNG.
    names : K object names.
    correct : (K, E, A) probability of the correct class on the cells of
        :func:`av_drake.recognition.training.plot_grid`
        (A azimuths tiling [-180, 180) deg, E elevations tiling the band).
    elevation_range_deg : (2,) the band.
    per_class_accuracy : dict name -> held-out accuracy (shown in the titles).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = len(names)
    cols = min(k, 4)
    rows = int(np.ceil(k / cols))
    fig, axes = plt.subplots(
        rows, cols, figsize=(3.6 * cols + 1.0, 2.6 * rows + 0.5), squeeze=False, layout="constrained"
    )
    # Cell edges of the evenly tiled grid of plot_grid().
    n_el, n_az = correct.shape[1:]
    az_edges = np.linspace(-180.0, 180.0, n_az + 1)
    el_edges = np.linspace(*elevation_range_deg, n_el + 1)
    mesh = None
    for c in range(rows * cols):
        ax = axes[c // cols][c % cols]
        if c >= k:
            ax.axis("off")
            continue
        mesh = ax.pcolormesh(
            az_edges, el_edges, correct[c], vmin=0.0, vmax=1.0, cmap="viridis", shading="flat"
        )
        ax.set_title(f"{names[c]} (test acc {per_class_accuracy[names[c]]:.2f})", fontsize=9)
        ax.set_xlabel("azimuth in object frame (deg)", fontsize=8)
        ax.set_ylabel("elevation (deg)", fontsize=8)
        ax.tick_params(labelsize=7)
    fig.colorbar(mesh, ax=axes.ravel().tolist(), label="P(correct class)")
    fig.suptitle("Recognizability over the viewsphere")
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
