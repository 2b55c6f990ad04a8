"""Offline plots (matplotlib, Agg backend): trajectories PNG and an animated GIF."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

import numpy as np  # noqa: E402

DISC_PERIOD = 2.0  # s between the robot discs drawn along each trajectory


def _colors(n: int):
    cmap = plt.get_cmap("tab10")
    return [cmap(i % 10) for i in range(n)]


def _setup_axes(ax, scenario, states):
    pts = np.concatenate([states[:, :, :2].reshape(-1, 2),
                          np.array([a.goal for a in scenario.agents])])
    lo, hi = pts.min(axis=0) - 1.0, pts.max(axis=0) + 1.0
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)


def draw_trajectories(ax, result, title: str | None = None) -> None:
    """Trajectories with start (square), goal (star) and robot discs every DISC_PERIOD seconds."""
    scenario = result.scenario
    r = scenario.simulation.robot_radius
    times, states = result.times, result.states
    _setup_axes(ax, scenario, states)
    step = max(1, int(round(DISC_PERIOD / max(np.median(np.diff(times)), 1e-9)))) if len(times) > 1 else 1
    for n, (agent, color) in enumerate(zip(scenario.agents, _colors(scenario.num_agents))):
        xy = states[:, n, :2]
        style = "--" if agent.scripted is not None else "-"
        label = agent.name + (" (scripted)" if agent.scripted is not None else "")
        ax.plot(xy[:, 0], xy[:, 1], style, color=color, lw=1.8, label=label)
        ax.plot(*agent.start[:2], "s", color=color, ms=8)
        ax.plot(*agent.goal, "*", color=color, ms=14, mec="k")
        for k in range(0, len(times), step):
            alpha = 0.15 + 0.6 * k / max(len(times) - 1, 1)
            ax.add_patch(Circle(xy[k], r, fc=color, ec="k", lw=0.5, alpha=alpha))
            ax.annotate(f"{times[k]:.0f}", xy[k], fontsize=6, ha="center", va="center")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or f"{result.controller}: trajectories (discs every {DISC_PERIOD:.0f} s)")


def plot_trajectories(result, path: str | Path) -> Path:
    """Write the trajectory figure of one run as a PNG."""
    fig, ax = plt.subplots(figsize=(7, 7))
    draw_trajectories(ax, result)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def animate_trajectories(result, path: str | Path, fps: int = 10, max_frames: int = 120) -> Path:
    """Write an animated GIF of the run (one frame per logged sample, at most ``max_frames``)."""
    scenario = result.scenario
    r = scenario.simulation.robot_radius
    times, states = result.times, result.states
    frames = np.unique(np.linspace(0, len(times) - 1, min(len(times), max_frames)).astype(int))
    fig, ax = plt.subplots(figsize=(5, 5), dpi=80)
    _setup_axes(ax, scenario, states)
    colors = _colors(scenario.num_agents)
    lines, discs = [], []
    for n, (agent, color) in enumerate(zip(scenario.agents, colors)):
        ax.plot(*agent.goal, "*", color=color, ms=14, mec="k")
        (line,) = ax.plot([], [], "-", color=color, lw=1.5, label=agent.name)
        disc = Circle(states[0, n, :2], r, fc=color, ec="k", alpha=0.7)
        ax.add_patch(disc)
        lines.append(line)
        discs.append(disc)
    title = ax.set_title("")
    ax.legend(loc="upper right", fontsize=8)

    def update(k):
        for n in range(scenario.num_agents):
            lines[n].set_data(states[:k + 1, n, 0], states[:k + 1, n, 1])
            discs[n].center = tuple(states[k, n, :2])
        title.set_text(f"{result.controller}  t = {times[k]:.1f} s")
        return lines + discs + [title]

    anim = FuncAnimation(fig, update, frames=frames, blit=False)
    anim.save(str(path), writer=PillowWriter(fps=fps))
    plt.close(fig)
    return Path(path)


def _class_label(signature: dict) -> str:
    return ", ".join(f"{k}:{v}" for k, v in signature.items()) or "-"


def plot_homotopy_paths(scenario, positions, plan, path) -> Path:
    """Each agent's class-representative paths among the others' disks (like the paper's Fig. 5e);
    a disk is where the agent's planner placed the other (an arrow from where it is now)."""
    names = scenario.agent_names
    N = scenario.num_agents
    cols = min(N, 3)
    rows = (N + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 5 * rows), squeeze=False)
    r = scenario.planner.clearance
    for i, ax in enumerate(axes.flat):
        if i >= N:
            ax.axis("off")
            continue
        for j in range(N):
            if j != i:
                # the disk where i's planner placed j (planner.others: predicted: where they meet)
                at = positions[j] if plan.seen is None else plan.seen[i][j]
                ax.add_patch(Circle(at, r, fc="0.85", ec="0.4"))
                ax.annotate(names[j], at, ha="center", va="center", fontsize=8)
                if plan.seen is not None and np.hypot(*(at - positions[j])) > 1e-6:
                    ax.plot(*positions[j], "o", color="0.5", ms=4)
                    ax.annotate("", at, positions[j], arrowprops={"arrowstyle": "->", "color": "0.5"})
        cmap = plt.get_cmap("viridis")
        paths = plan.per_agent[i]
        for n, p in enumerate(paths):
            ax.plot(p.points[:, 0], p.points[:, 1], color=cmap(n / max(len(paths) - 1, 1)),
                    lw=1.5, label=f"{_class_label(p.signature(names))} ({p.length:.1f} m)")
        ax.plot(*positions[i], "s", color="C3", ms=8)
        ax.plot(*scenario.agents[i].goal, "*", color="C3", ms=14, mec="k")
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        ax.set_title(f"{names[i]}: {len(paths)} classes")
        ax.legend(fontsize=6, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_joint_combinations(scenario, candidates, titles, times, index: int, dt: float, path) -> Path:
    """Joint combinations side by side with every agent's position at resample ``index``
    (like the paper's Fig. 6), with d_th circles showing who counts as too close."""
    from .homotopy.prefilter import resample_by_time

    names = scenario.agent_names
    d_th = scenario.prefilter.proximity_threshold
    fig, axes = plt.subplots(1, len(candidates), figsize=(6 * len(candidates), 6), squeeze=False)
    colors = _colors(scenario.num_agents)
    for ax, cand, title in zip(axes.flat, candidates, titles):
        for p in cand.paths:
            c = colors[p.agent]
            ax.plot(p.points[:, 0], p.points[:, 1], color=c, lw=1.5, label=names[p.agent])
            at = resample_by_time(p.points, times[index:index + 1], dt)[0]
            ax.plot(*at, "o", color=c, ms=9, mec="k")
            ax.add_patch(Circle(at, d_th / 2, fc="none", ec=c, ls=":"))
            ax.plot(*scenario.agents[p.agent].goal, "*", color=c, ms=12, mec="k")
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(f"{title}: score {cand.score:.2f} (proximity {cand.proximity:.2f}), "
                     f"s = {index}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_comparison(results, path) -> Path:
    """Trajectories of several controllers on one scenario, side by side (paper Fig. 4a/b)."""
    fig, axes = plt.subplots(1, len(results), figsize=(6 * len(results), 6), squeeze=False)
    for ax, result in zip(axes.flat, results):
        draw_trajectories(ax, result, title=result.controller)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
