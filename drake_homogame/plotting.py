"""Offline plots (matplotlib, Agg backend): trajectories PNG and an animated GIF."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

import numpy as np  # noqa: E402

from .view import agent_colors  # noqa: E402

DISC_PERIOD = 2.0  # s between the robot discs drawn along each trajectory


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


def _pair_name(scenario, pair) -> str:
    return "–".join(scenario.agent_names[n] for n in pair)


def run_title(result) -> str:
    """A run's title: '<scenario>, <controller>' (the controller alone for a run without a name)."""
    name = getattr(result, "name", "")
    return f"{name}, {result.controller}" if name else result.controller


def draw_trajectories(ax, result, title: str | None = None) -> None:
    """Trajectories with start (square) and goal (star), robot discs every DISC_PERIOD seconds
    labelled with the time (not again where a robot waits), the closest approach (a dotted
    line between the pair) and every collision (a red cross)."""
    from matplotlib.lines import Line2D

    from .metrics import closest_approach, collision_events

    scenario = result.scenario
    r = scenario.simulation.robot_radius
    times, states = result.times, result.states
    _setup_axes(ax, scenario, states)
    step = max(1, int(round(DISC_PERIOD / max(np.median(np.diff(times)), 1e-9)))) if len(times) > 1 else 1
    for n, (agent, color) in enumerate(zip(scenario.agents, agent_colors(scenario))):
        xy = states[:, n, :2]
        style = "--" if agent.scripted is not None else "-"
        label = agent.name + (" (scripted)" if agent.scripted is not None else "")
        ax.plot(xy[:, 0], xy[:, 1], style, color=color, lw=1.8, label=label)
        ax.plot(*agent.start[:2], "s", color=color, ms=8)
        ax.plot(*agent.goal, "*", color=color, ms=14, mec="k")
        last = None
        for k in range(0, len(times), step):
            if last is not None and np.hypot(*(xy[k] - last)) < r:
                continue  # waiting: one disc and label for the stay
            alpha = 0.15 + 0.6 * k / max(len(times) - 1, 1)
            ax.add_patch(Circle(xy[k], r, fc=color, ec="k", lw=0.5, alpha=alpha))
            ax.annotate(f"{times[k]:.0f}", xy[k], fontsize=6, ha="center", va="center")
            last = xy[k]
    handles = [Line2D([], [], ls="none", marker="s", color="0.45", ms=7, label="start"),
               Line2D([], [], ls="none", marker="*", color="0.45", mec="k", ms=11, label="goal"),
               Line2D([], [], ls="none", marker="o", color="0.75", mec="k", ms=9,
                      label=f"robot every {DISC_PERIOD:g} s (time [s])")]
    closest = closest_approach(times, states)
    if closest is not None:
        a, b = states[closest["index"], closest["pair"], :2]
        ax.plot(*np.stack([a, b]).T, ":", color="k", lw=1.2, marker="o", ms=3)
        handles.append(Line2D([], [], ls=":", color="k", marker="o", ms=3, label=(
            f"closest: {_pair_name(scenario, closest['pair'])} {closest['distance']:.2f} m "
            f"at {closest['time']:.1f} s")))
    for e in collision_events(times, states, r):
        mid = states[e["index"], e["pair"], :2].mean(axis=0)
        ax.plot(*mid, "X", color="red", ms=13, mec="k", zorder=5)
        ax.annotate(f"{e['time']:.1f} s", mid, xytext=(6, 6), textcoords="offset points", fontsize=7,
                    color="red")
        handles.append(Line2D([], [], ls="none", marker="X", color="red", mec="k", ms=9, label=(
            f"collision: {_pair_name(scenario, e['pair'])} {e['distance']:.2f} m at {e['time']:.1f} s")))
    ax.legend(handles=ax.get_legend_handles_labels()[0] + handles, loc="best", fontsize=7)
    ax.set_title(title or f"{run_title(result)}: trajectories")


def plot_trajectories(result, path: str | Path) -> Path:
    """Write the trajectory figure of one run as a PNG."""
    fig, ax = plt.subplots(figsize=(7, 7))
    draw_trajectories(ax, result)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def animate_trajectories(result, path: str | Path, fps: int = 10, max_frames: int = 120) -> Path:
    """Write an animated GIF of the run (one frame per logged sample, at most ``max_frames``):
    discs with their heading, and the closest pair's distance now (red when in contact)."""
    from .metrics import pair_distances, pairs

    scenario = result.scenario
    r = scenario.simulation.robot_radius
    times, states = result.times, result.states
    frames = np.unique(np.linspace(0, len(times) - 1, min(len(times), max_frames)).astype(int))
    fig, ax = plt.subplots(figsize=(5, 5), dpi=80)
    _setup_axes(ax, scenario, states)
    colors = agent_colors(scenario)
    lines, discs, headings = [], [], []
    for n, (agent, color) in enumerate(zip(scenario.agents, colors)):
        ax.plot(*agent.goal, "*", color=color, ms=14, mec="k")
        (line,) = ax.plot([], [], "-", color=color, lw=1.5, label=agent.name)
        disc = Circle(states[0, n, :2], r, fc=color, ec="k", alpha=0.7)
        ax.add_patch(disc)
        (heading,) = ax.plot([], [], "-", color="k", lw=2)
        lines.append(line)
        discs.append(disc)
        headings.append(heading)
    (closest,) = ax.plot([], [], ":", color="k", lw=1)
    title = ax.set_title("", fontsize=9)
    ax.legend(loc="upper right", fontsize=8)
    d, ij = pair_distances(states), pairs(scenario.num_agents)

    def update(k):
        for n in range(scenario.num_agents):
            x, y, theta = states[k, n]
            lines[n].set_data(states[:k + 1, n, 0], states[:k + 1, n, 1])
            discs[n].center = (x, y)
            headings[n].set_data([x, x + r * np.cos(theta)], [y, y + r * np.sin(theta)])
        text = f"{run_title(result)}  t = {times[k]:.1f} s"
        if d.size:
            p = int(np.argmin(d[k]))
            i, j = ij[p]
            closest.set_data(states[k, [i, j], 0], states[k, [i, j], 1])
            text += f"   closest {_pair_name(scenario, (i, j))} {d[k, p]:.2f} m"
            title.set_color("red" if d[k, p] < 2 * r else "black")
        title.set_text(text)
        return lines + discs + headings + [closest, title]

    anim = FuncAnimation(fig, update, frames=frames, blit=False)
    anim.save(str(path), writer=PillowWriter(fps=fps))
    plt.close(fig)
    return Path(path)


def _class_label(signature: dict) -> str:
    return ", ".join(f"{k}:{v}" for k, v in signature.items()) or "-"


def plot_homotopy_paths(scenario, positions, plan, path) -> Path:
    """Each agent's class-representative paths among the others' disks (like the paper's Fig. 5e);
    a disk is where the agent's planner placed the other (an arrow from where it is now), at
    the radius it used (``planner.clearance``, less near the agent's start or goal)."""
    from .homotopy.planner import build_agent_graph

    names = scenario.agent_names
    N = scenario.num_agents
    cols = min(N, 3)
    rows = (N + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 5 * rows), squeeze=False)
    for i, ax in enumerate(axes.flat):
        if i >= N:
            ax.axis("off")
            continue
        # where i's planner placed the others (planner.others: predicted: where they meet)
        seen = positions if plan.seen is None else plan.seen[i]
        radii = dict(zip([j for j in range(N) if j != i],
                         build_agent_graph(i, seen, np.asarray(scenario.agents[i].goal, float),
                                           scenario.planner).radii))
        for j in range(N):
            if j != i:
                at = seen[j]
                ax.add_patch(Circle(at, radii[j], fc="0.85", ec="0.4"))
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
    colors = agent_colors(scenario)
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


def metrics_summary(metrics: dict) -> str:
    """A few lines of a run's key metrics, for a figure."""
    driven = [a for a in metrics["agents"] if not a["scripted"] and not a.get("observed")]
    done = [a["completion_time"] for a in driven if a["reached"]]
    lines = [f"success: {'yes' if metrics['success'] else 'no'}   collisions: {metrics['collisions']}",
             f"reached: {len(done)}/{len(driven)}"
             + (f", mean time {np.mean(done):.1f} s, last {max(done):.1f} s" if done else ""),
             f"mean path {np.mean([a['path_length'] for a in driven]):.2f} m" if driven else "",
             f"inter-agent distance: min {metrics['min_inter_agent_distance']:.2f} m, "
             f"mean {metrics['mean_inter_agent_distance']:.2f} m"]
    if metrics.get("solver_failures"):
        lines.append(f"failed ticks: {metrics['solver_failures']}")
    return "\n".join(line for line in lines if line)


def plot_comparison(results, path) -> Path:
    """Trajectories of several controllers on one scenario, side by side (paper Fig. 4a/b),
    each with its key metrics."""
    from .metrics import compute_metrics

    fig, axes = plt.subplots(1, len(results), figsize=(6 * len(results), 6.8), squeeze=False)
    for ax, result in zip(axes.flat, results):
        draw_trajectories(ax, result, title=run_title(result))
        ax.text(0.01, -0.09, metrics_summary(compute_metrics(result)), transform=ax.transAxes,
                fontsize=8, va="top", family="monospace")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


# The paper's Table II (its SQP-RTI rows), mean per tick [ms] at N = 3, 4, 5, 6.
PAPER_TABLE_II = {"planner_ms": (16.0, 20.0, 30.0, 337.0), "prefilter_ms": (0.35, 1.5, 21.0, 624.0),
                  "game_ms": (6.0, 22.7, 117.0, 183.0), "total_ms": (22.35, 44.2, 168.0, 1144.0)}
PAPER_AGENTS = (3, 4, 5, 6)
TIMING_STAGES = (("planner_ms", "planner"), ("prefilter_ms", "prefilter"), ("game_ms", "game"),
                 ("total_ms", "total"))


def plot_timing(table: dict, solver: str, path) -> Path:
    """Time per tick against N, log scale, per stage: the median of ``benchmark timing``'s
    ``table`` (``timing.json``, one solver mode) as lines, the paper's Table II (SQP-RTI,
    means) as hollow markers beside it."""
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    rows = sorted((int(key.split("/")[1]), row) for key, row in table.items() if key.split("/")[0] == solver)
    for color, (stage, label) in zip(colors, TIMING_STAGES):
        pts = [(n, row[stage]["median"]) for n, row in rows if row.get(stage)]
        if pts:
            n, v = np.array(pts).T
            ax.plot(n, np.maximum(v, 1e-3), "o-", color=color, label=f"{label} (ours, median)")
        ax.plot(PAPER_AGENTS, PAPER_TABLE_II[stage], "s--", mfc="none", color=color, alpha=0.7,
                label=f"{label} (paper, mean)")
    ax.set_yscale("log")
    ax.set_xlabel("agents N")
    ax.set_ylabel("time per tick [ms]")
    ax.set_title(f"Time per tick, {solver}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
