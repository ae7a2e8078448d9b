"""Plots of one recognition run, like the paper's figures (matplotlib, Agg backend, PNG files)."""

from pathlib import Path

from av_drake.experiment_common import pyplot


def plot_recognition_run(out_dir, trajectory, summary, class_names) -> list:
    """Write ``probability.png`` (Fig. 7b) and ``objective_velocity.png`` (Fig. 15).

    ``trajectory`` : (N, 15) array with the columns of ``av_drake.recognition.loop.TRAJECTORY_COLUMNS``.
    """
    plt = pyplot()
    out = Path(out_dir)
    t = trajectory[:, 0]
    paths = []

    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.plot(t, trajectory[:, 14], label=f"p(true = {summary.get('true_class')})")
    ax.plot(t, trajectory[:, 13], "--", label="p(most probable class)")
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
    a1.plot(t, trajectory[:, 8], label="objective f")
    a1.plot(t, trajectory[:, 9], "--", label="success value f_g")
    a1.set_ylabel("value")
    a1.legend(fontsize=8)
    a2.step(t, trajectory[:, 10], where="post", label="u_x")
    a2.step(t, trajectory[:, 11], where="post", label="u_y")
    a2.set_ylabel("velocity ref. (m/s)")
    a2.set_xlabel("time (s)")
    a2.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out / "objective_velocity.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths
