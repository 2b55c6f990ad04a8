"""The paper's experiments as resumable, parallel job sweeps (Table I, stress, Table II, Exp. 1).

A job is a plain dict (picklable, JSON-able); ``run_job`` turns it into a result dict and never
raises: an exception inside a run is caught and recorded with its traceback. ``execute`` runs
jobs in this process, in a local process pool (one process per worker, BLAS threads pinned to
1) or on a Dask cluster, and appends every finished result to a JSON-lines file at once, so an
interrupted sweep resumed with ``resume=True`` redoes only the missing jobs. Every job is
seeded, so results do not depend on the number of workers or their order.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from .config import REPO_DIAGRAMS, preset_assignments
from .interrupt import ignore_sigint
from .threads import pin_blas_threads

def job_key(job: dict) -> str:
    return "|".join(f"{k}={job[k]}" for k in sorted(job) if k not in ("keep_trajectory", "keep_ticks"))



def _scenario_for(job: dict):
    from .config import load_scenario
    from .scenarios import random_scenario

    if job.get("scenario"):
        scenario = load_scenario(job["scenario"])
    elif job.get("walkers"):
        from .scenarios import walker_scenario
        scenario = walker_scenario(int(job["seed"]))
    else:
        scenario = random_scenario(int(job["agents"]), int(job["seed"]))
    scenario.controller = job["controller"]
    if job.get("solver"):
        scenario.game.solver = job["solver"]
    if job.get("time_limit"):
        scenario.simulation.time_limit = float(job["time_limit"])
    if job.get("set"):
        from .config import apply_overrides
        scenario = apply_overrides(scenario, job["set"].split(";"))
    return scenario


def _run_simulation(job: dict) -> dict:
    from .diagram import simulate
    from .metrics import compute_metrics

    result = simulate(_scenario_for(job))
    if result.termination == "interrupted":
        raise KeyboardInterrupt  # not a result: the sweep stops, --resume runs it again
    out = {"metrics": compute_metrics(result)}
    if job.get("keep_trajectory"):
        out["trajectory"] = {"times": np.round(result.times, 3).tolist(),
                             "states": np.round(result.states, 4).tolist()}
    if job.get("keep_ticks"):
        out["ticks"] = {f: np.round(v, 4).tolist() for f, v in result.diagnostics.items()
                        if f.endswith("_ms")}
    return out


# Experiment 1's OCP solved to convergence: SQP-RTI iterated (it converges to SNOPT's solution,
# tests/test_sqp_rti.py), every step taken
EXPERIMENT1_SOLVER = ("game.solver=sqp-rti", "game.rti_iterations=15", "game.rti_early_exit=false")


def _run_prefilter_rank(job: dict) -> dict:
    from .benchmarks import rich_configuration
    from .config import Scenario, apply_overrides
    from .game.homotopy_game import HomotopyGame, solve_candidate
    from .homotopy import prefilter_top_k
    from .scenarios import random_agents

    s = Scenario()
    s.agents = random_agents(int(job["agents"]), int(job["seed"]))
    s = apply_overrides(s, [*EXPERIMENT1_SOLVER, *(job["set"].split(";") if job.get("set") else [])])
    c = s.control
    positions, goals, per_agent = rich_configuration(int(job["agents"]), int(job["seed"]), s)
    heading = np.arctan2(goals[:, 1] - positions[:, 1], goals[:, 0] - positions[:, 0])
    x = np.column_stack([positions, heading])
    ranked = prefilter_top_k(per_agent, s.prefilter, c.dt, k=int(np.prod([len(p) for p in per_agent])))
    game = HomotopyGame(s)
    costs = []
    for cand in ranked:  # open loop from the references (no cached plan)
        sol = solve_candidate(game.ocp, c, x, [p.points for p in cand.paths], None, ())
        costs.append(sol.cost if sol.success else float("inf"))
    costs = np.array(costs)
    best = int(np.argmin(costs)) if np.isfinite(costs).any() else -1
    return {"num_valid": len(ranked), "feasible": int(np.isfinite(costs).sum()),
            "best_rank": best + 1 if best >= 0 else None}


def _stored_result(record: dict):
    """A stand-in for a SimulationResult, from a result record that kept its trajectory."""
    from types import SimpleNamespace

    return SimpleNamespace(scenario=_scenario_for(record["job"]), controller=record["job"]["controller"],
                           times=np.array(record["trajectory"]["times"]),
                           states=np.array(record["trajectory"]["states"]))


def _plot_stored_trajectories(records: list, path: Path, title) -> None:
    """Stored trajectories side by side; ``title(record)`` names each panel."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plotting import draw_trajectories

    fig, axes = plt.subplots(1, len(records), figsize=(6 * len(records), 6), squeeze=False)
    for ax, r in zip(axes.flat, records):
        draw_trajectories(ax, _stored_result(r), title=title(r))
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run_job(job: dict) -> dict:
    """Run one job; never raises. The result carries the job, its key and a status."""
    out = {"key": job_key(job), "job": job}
    try:
        if job["kind"] == "prefilter-rank":
            out.update(_run_prefilter_rank(job))
        else:
            out.update(_run_simulation(job))
        out["status"] = "ok"
    except Exception as exc:  # recorded, the sweep goes on
        out["status"] = "crash"
        out["error"] = f"{type(exc).__name__}: {exc}"
        out["traceback"] = traceback.format_exc()
    return out


def load_results(path: Path) -> dict:
    """Finished results by key; a torn last line (interrupted write) is ignored."""
    done = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                continue
            done[r["key"]] = r
    return done


def _sweep_worker(parent: int) -> None:
    """A sweep's worker process: one BLAS thread; Ctrl-C is the parent's to handle; it ends
    when the sweep's process ``parent`` is gone (killed, it cannot stop its workers, which
    would run their jobs on and skew whatever is timed next)."""
    pin_blas_threads()
    ignore_sigint()
    threading.Thread(target=_exit_without, args=(parent,), daemon=True).start()


def _exit_without(parent: int, period: float = 1.0) -> None:
    while os.getppid() == parent:
        time.sleep(period)
    os._exit(1)


def execute(jobs: list, results_path: Path, workers: int = 1, scheduler: str | None = None,
            resume: bool = False, progress: bool = True, description: str = "jobs",
            overrides=()) -> list:
    """Run the jobs not yet in ``results_path``; return all results in job order.

    ``overrides`` (``section.field=value`` strings, ``config.apply_overrides``) apply to every
    job's scenario and are part of its key. Ctrl-C stops the sweep (KeyboardInterrupt is
    raised again); what finished is already on disk for ``resume``.
    """
    if overrides:
        jobs = [dict(j, set=";".join(overrides)) for j in jobs]
    results_path = Path(results_path)
    results_path.parent.mkdir(parents=True, exist_ok=True)
    done = load_results(results_path) if resume else {}
    # Rewrite the file with the complete results only (drops a line torn by an interruption).
    results_path.write_text("".join(json.dumps(r) + "\n" for r in done.values()))
    todo = [j for j in jobs if job_key(j) not in done]
    bar = None
    if progress and todo:
        from tqdm import tqdm
        bar = tqdm(total=len(todo), desc=description, unit="run")

    def record(result):
        done[result["key"]] = result
        with open(results_path, "a") as f:
            f.write(json.dumps(result) + "\n")
        if bar is not None:
            bar.update(1)

    try:
        if scheduler:
            from dask.distributed import Client
            from dask.distributed import as_completed as dask_completed
            with Client(scheduler) as client:
                futures = client.map(run_job, todo, pure=False)
                for future in dask_completed(futures):
                    record(future.result())
        elif workers <= 1:
            for job in todo:
                record(run_job(job))
        else:
            pool = ProcessPoolExecutor(workers, mp_context=get_context("spawn"),
                                       initializer=_sweep_worker, initargs=(os.getpid(),))
            try:
                futures = [pool.submit(run_job, j) for j in todo]
                for future in as_completed(futures):
                    record(future.result())
            except KeyboardInterrupt:  # the workers ignore SIGINT: stop them here, now
                for process in list(getattr(pool, "_processes", {}).values()):
                    process.terminate()
                pool.shutdown(wait=False, cancel_futures=True)
                raise
            pool.shutdown()
    except KeyboardInterrupt:
        print(f"\ninterrupted: {len(done)} of {len(jobs)} results are in {results_path}; "
              f"rerun with --resume for the rest", file=sys.stderr)
        raise
    finally:
        if bar is not None:
            bar.close()
    return [done[job_key(j)] for j in jobs if job_key(j) in done]


# --------------------------------------------------------------------------------------
# Table I
# --------------------------------------------------------------------------------------


def table1_jobs(trials: int, agents: int, controllers, time_limit=None, first_seed: int = 0,
                solver=None) -> list:
    jobs = [{"kind": "run", "controller": c, "agents": agents, "seed": first_seed + t,
             "time_limit": time_limit, "keep_trajectory": t == 0}
            for t in range(trials) for c in controllers]
    if solver:
        for j in jobs:
            j["solver"] = solver
    return jobs


def _mean_std(values) -> dict:
    v = np.asarray([x for x in values if x is not None], dtype=float)
    if v.size == 0:
        return {"mean": None, "std": None, "n": 0}
    return {"mean": float(v.mean()), "std": float(v.std()), "n": int(v.size)}


def _relative(value, reference):
    if value is None or reference in (None, 0):
        return None
    return 100.0 * (value - reference) / reference


def table1_summary(results: list, controllers, reference: str = "baseline") -> dict:
    """Per controller: means, relative % against ``reference``, wins and outcome counts."""
    by = {c: [r for r in results if r["job"]["controller"] == c] for c in controllers}
    summary = {}
    for c, runs in by.items():
        ok = [r for r in runs if r["status"] == "ok"]
        agents = [a for r in ok for a in r["metrics"]["agents"] if not a["scripted"]]
        summary[c] = {
            "runs": len(runs),
            "crashes": len(runs) - len(ok),
            "success": sum(r["metrics"]["success"] for r in ok),
            "collision_runs": sum(r["metrics"]["collisions"] > 0 for r in ok),
            "timeout_runs": sum(not all(a["reached"] for a in r["metrics"]["agents"] if not a["scripted"]) for r in ok),
            "solver_failure_runs": sum(r["metrics"]["solver_failures"] > 0 for r in ok),
            "solver_failures": sum(r["metrics"]["solver_failures"] for r in ok),
            "path_length": _mean_std(a["path_length"] for a in agents if a["reached"]),
            "completion_time": _mean_std(a["completion_time"] for a in agents if a["reached"]),
            "min_inter_agent_distance": _mean_std(r["metrics"]["min_inter_agent_distance"] for r in ok),
            "mean_inter_agent_distance": _mean_std(r["metrics"]["mean_inter_agent_distance"] for r in ok),
            "wins_shortest_path": 0.0,
            "wins_fastest_time": 0.0,
        }
    # Wins per agent instance (seed, agent): among the controllers where it reached its goal,
    # the shortest path / earliest arrival scores 1; a tie splits the point.
    instances = {}
    for c, runs in by.items():
        for r in runs:
            if r["status"] != "ok":
                continue
            for a in r["metrics"]["agents"]:
                if a["reached"] and not a["scripted"]:
                    instances.setdefault((r["job"]["seed"], a["name"]), {})[c] = a
    for inst in instances.values():
        for field, win in (("path_length", "wins_shortest_path"), ("completion_time", "wins_fastest_time")):
            best = min(a[field] for a in inst.values())
            winners = [c for c, a in inst.items() if a[field] <= best + 1e-9]
            for c in winners:
                summary[c][win] += 1.0 / len(winners)
    if reference in summary:
        ref = summary[reference]
        for c, s in summary.items():
            s["relative_%"] = {
                k: _relative(s[k]["mean"], ref[k]["mean"])
                for k in ("path_length", "completion_time", "min_inter_agent_distance", "mean_inter_agent_distance")}
            s["relative_%"]["wins_shortest_path"] = _relative(s["wins_shortest_path"], ref["wins_shortest_path"])
            s["relative_%"]["wins_fastest_time"] = _relative(s["wins_fastest_time"], ref["wins_fastest_time"])
    return summary


def _robots(metrics: dict) -> list:
    """The agents of a run the controller commands (not scripted, not observed-only)."""
    return [a for a in metrics["agents"] if not a["scripted"] and not a.get("observed")]


def _pct(v) -> str:
    return "-" if v is None else f"{v:+.1f} %"


def _fmt(stat, rel=None, digits=2):
    if stat["mean"] is None:
        return "-"
    text = f"{stat['mean']:.{digits}f} ± {stat['std']:.{digits}f}"
    if rel is not None:
        text += f" ({rel:+.1f}%)"
    return text


def table1_markdown(summary: dict, trials: int, agents: int) -> str:
    lines = [f"Table I: {trials} seeded scenarios, {agents} agents (relative % against the baseline game)", "",
             "| controller | path length [m] | min inter-agent dist [m] | mean inter-agent dist [m] | completion time [s] |",
             "|---|---|---|---|---|"]
    for c, s in summary.items():
        rel = s.get("relative_%", {})
        lines.append(f"| {c} | {_fmt(s['path_length'], rel.get('path_length'))} | "
                     f"{_fmt(s['min_inter_agent_distance'], rel.get('min_inter_agent_distance'))} | "
                     f"{_fmt(s['mean_inter_agent_distance'], rel.get('mean_inter_agent_distance'))} | "
                     f"{_fmt(s['completion_time'], rel.get('completion_time'))} |")
    lines += ["", "| controller | shortest-path wins | fastest-time wins | success | collision runs | "
                  "timeout runs | runs with solver failures (failures) | crashes |",
              "|---|---|---|---|---|---|---|---|"]
    for c, s in summary.items():
        lines.append(f"| {c} | {s['wins_shortest_path']:.1f} | {s['wins_fastest_time']:.1f} | "
                     f"{s['success']}/{s['runs']} | {s['collision_runs']} | {s['timeout_runs']} | "
                     f"{s['solver_failure_runs']} ({s['solver_failures']}) | {s['crashes']} |")
    return "\n".join(lines) + "\n"


def write_runs_csv(results: list, path: Path) -> None:
    import csv

    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["seed", "agents", "controller", "status", "agent", "reached", "completion_time",
                    "path_length", "run_success", "run_collisions", "run_solver_failures",
                    "run_min_inter_agent_distance", "run_mean_inter_agent_distance"])
        for r in results:
            j = r["job"]
            if r["status"] != "ok":
                w.writerow([j["seed"], j["agents"], j["controller"], r["status"]] + [""] * 9)
                continue
            m = r["metrics"]
            for a in m["agents"]:
                w.writerow([j["seed"], j["agents"], j["controller"], "ok", a["name"], a["reached"],
                            a["completion_time"], round(a["path_length"], 4), m["success"],
                            m["collisions"], m["solver_failures"],
                            round(m["min_inter_agent_distance"], 4), round(m["mean_inter_agent_distance"], 4)])


def plot_table1(results: list, controllers, out: Path) -> list:
    """Box plots of path length, completion time and minimum distance; the first scenario's
    trajectories for every controller."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in results if r["status"] == "ok"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    series = {
        "path length [m]": lambda r: [a["path_length"] for a in r["metrics"]["agents"] if a["reached"]],
        "completion time [s]": lambda r: [a["completion_time"] for a in r["metrics"]["agents"] if a["reached"]],
        "min inter-agent distance [m]": lambda r: [r["metrics"]["min_inter_agent_distance"]],
    }
    for ax, (label, get) in zip(axes, series.items()):
        data = [[v for r in ok if r["job"]["controller"] == c for v in get(r)] for c in controllers]
        ax.boxplot([d if d else [np.nan] for d in data], tick_labels=list(controllers))
        ax.set_title(label)
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    box = out / "table1_boxplots.png"
    fig.savefig(box, dpi=110)
    plt.close(fig)
    written = [box]

    firsts = [r for r in ok if r.get("trajectory")]
    if firsts:
        traj = out / "table1_trajectories.png"
        _plot_stored_trajectories(firsts, traj, lambda r: f"{r['job']['controller']} (seed {r['job']['seed']})")
        written.append(traj)
    return written


def run_table1(trials: int, agents: int, out: Path, controllers=("homotopy", "baseline", "nh-orca"),
               workers: int = 1, scheduler=None, resume=False, time_limit=None, progress=True,
               solver=None, overrides=(), first_seed: int = 0) -> dict:
    out = Path(out)
    jobs = table1_jobs(trials, agents, controllers, time_limit, first_seed, solver=solver)
    results = execute(jobs, out / "results.jsonl", workers, scheduler, resume, progress, "table1", overrides)
    summary = table1_summary(results, controllers)
    md = table1_markdown(summary, trials, agents)
    (out / "table1.md").write_text(md)
    (out / "table1.json").write_text(json.dumps({"trials": trials, "agents": agents, "summary": summary,
                                                 "complete": len(results) == len(jobs)}, indent=2) + "\n")
    write_runs_csv(results, out / "runs.csv")
    plot_table1(results, controllers, out)
    return {"markdown": md, "summary": summary, "results": results, "complete": len(results) == len(jobs)}


# --------------------------------------------------------------------------------------
# Irrational case, stress sweep, Table II, Experiment 1
# --------------------------------------------------------------------------------------


def run_irrational(scenario_path, out: Path, controllers=("homotopy", "baseline", "nh-orca"),
                   workers: int = 1, scheduler=None, resume=False, progress=True, solver=None, overrides=()) -> dict:
    """The irrational case for every controller: a side-by-side figure and an outcome table."""
    out = Path(out)
    jobs = [{"kind": "run", "controller": c, "scenario": str(scenario_path), "agents": 0, "seed": 0,
             "keep_trajectory": True, **({"solver": solver} if solver else {})} for c in controllers]
    results = execute(jobs, out / "results.jsonl", workers, scheduler, resume, progress, "irrational", overrides)
    lines = ["| controller | success | collisions | min inter-agent dist [m] | solver failures | "
             "completion times [s] |", "|---|---|---|---|---|---|"]
    for r in results:
        if r["status"] != "ok":
            lines.append(f"| {r['job']['controller']} | crash: {r['error']} | | | | |")
            continue
        m = r["metrics"]
        times = ", ".join(f"{a['name']} {a['completion_time']:.1f}" if a["reached"] else f"{a['name']} -"
                          for a in m["agents"] if not a["scripted"])
        lines.append(f"| {m['controller']} | {m['success']} | {m['collisions']} | "
                     f"{m['min_inter_agent_distance']:.2f} | {m['solver_failures']} | {times} |")
    md = "\n".join(lines) + "\n"
    (out / "irrational.md").write_text(md)
    ok = [r for r in results if r["status"] == "ok"]
    if ok:
        _plot_stored_trajectories(ok, out / "irrational.png",
                                  lambda r: f"{r['job']['controller']}: irrational R3")
    return {"markdown": md, "results": results}


def stress_jobs(trials: int, agent_counts, time_limit=None, solver=None, first_seed: int = 0) -> list:
    """The homotopy controller's runs of ``run_stress``: seeds first_seed .. first_seed +
    trials - 1 at each agent count."""
    return [{"kind": "run", "controller": "homotopy", "agents": n, "seed": first_seed + t,
             "time_limit": time_limit, **({"solver": solver} if solver else {})}
            for n in agent_counts for t in range(trials)]


def run_stress(trials: int, agent_counts, out: Path, workers: int = 1, scheduler=None,
               resume=False, time_limit=None, progress=True, solver=None, overrides=(),
               first_seed: int = 0) -> dict:
    """The homotopy controller on many seeded scenarios: crashes (must be 0), collisions,
    timeouts and solver fallbacks, with every failing seed listed."""
    out = Path(out)
    jobs = stress_jobs(trials, agent_counts, time_limit, solver, first_seed)
    results = execute(jobs, out / "results.jsonl", workers, scheduler, resume, progress, "stress", overrides)
    report = {}
    for n in agent_counts:
        rs = [r for r in results if r["job"]["agents"] == n]
        ok = [r for r in rs if r["status"] == "ok"]
        report[n] = {
            "runs": len(rs),
            "crashes": [{"seed": r["job"]["seed"], "error": r["error"], "traceback": r["traceback"]}
                        for r in rs if r["status"] != "ok"],
            "collision_seeds": [r["job"]["seed"] for r in ok if r["metrics"]["collisions"] > 0],
            "timeout_seeds": [r["job"]["seed"] for r in ok
                              if not all(a["reached"] for a in r["metrics"]["agents"])],
            "fallback_seeds": [r["job"]["seed"] for r in ok if r["metrics"]["solver_failures"] > 0],
            "fallbacks": sum(r["metrics"]["solver_failures"] for r in ok),
        }
    lines = ["| N | runs | crashes | collisions | timeouts | runs with fallbacks (ticks) |", "|---|---|---|---|---|---|"]
    for n, s in report.items():
        lines.append(f"| {n} | {s['runs']} | {len(s['crashes'])} | {len(s['collision_seeds'])} | "
                     f"{len(s['timeout_seeds'])} | {len(s['fallback_seeds'])} ({s['fallbacks']}) |")
    rerun_sets = "".join(f" --set {o}" for o in ([f"game.solver={solver}"] if solver else []) + list(overrides))
    for n, s in report.items():
        for name in ("collision_seeds", "timeout_seeds"):
            if s[name]:
                lines.append(f"\nN={n} {name.replace('_', ' ')}: {s[name]} "
                             f"(rerun one: homogame run --agents {n} --seed SEED{rerun_sets})")
        for c in s["crashes"]:
            lines.append(f"\nN={n} crash, seed {c['seed']}: {c['error']}")
    md = "\n".join(lines) + "\n"
    (out / "stress.md").write_text(md)
    (out / "stress.json").write_text(json.dumps(report, indent=2) + "\n")
    return {"markdown": md, "report": report, "results": results}


def run_timing(trials: int, agent_counts, out: Path, workers: int = 1, scheduler=None,
               resume=False, time_limit=10.0, progress=True, solvers=("snopt", "sqp-rti"), overrides=()) -> dict:
    """Table II: per-tick time of planner, prefilter, game and the whole tick, per solver mode.

    Each trial simulates ``time_limit`` seconds of a seeded scenario with the homotopy game;
    every tick counts. Run with ``workers=1`` for timings free of contention between workers.
    Writes ``timing.md``, ``timing.json`` and, per solver mode, ``timing_<solver>.png``
    (``plotting.plot_timing``: per stage against N, beside the paper's Table II).
    """
    out = Path(out)
    jobs = [{"kind": "run", "controller": "homotopy", "solver": solver, "agents": n, "seed": t,
             "time_limit": time_limit, "keep_ticks": True}
            for solver in solvers for n in agent_counts for t in range(trials)]
    results = execute(jobs, out / "results.jsonl", workers, scheduler, resume, progress, "timing", overrides)
    table = {}
    for solver in solvers:
        for n in agent_counts:
            ticks = [r["ticks"] for r in results if r["job"]["agents"] == n
                     and r["job"]["solver"] == solver and r["status"] == "ok"]
            row = {}
            for stage in ("planner_ms", "prefilter_ms", "game_ms", "total_ms"):
                v = np.concatenate([np.asarray(t[stage]) for t in ticks]) if ticks else np.zeros(0)
                row[stage] = ({"mean": float(v.mean()), "std": float(v.std()),
                               "median": float(np.median(v)), "ticks": int(v.size)} if v.size else None)
            table[f"{solver}/{n}"] = row
    lines = ["| stage [ms], mean ± std (median) | " + " | ".join(f"N={n}" for n in agent_counts) + " |",
             "|---|" + "---|" * len(agent_counts)]
    labels = (("planner_ms", "homotopy planner"), ("prefilter_ms", "heuristic prefilter"),
              ("game_ms", "game, K candidates"), ("total_ms", "total per tick"))
    for solver in solvers:
        for stage, label in labels:
            if stage in ("planner_ms", "prefilter_ms") and solver != solvers[0]:
                continue  # the same planner in every mode
            cells = []
            for n in agent_counts:
                st = table[f"{solver}/{n}"][stage]
                cells.append("-" if st is None else f"{st['mean']:.1f} ± {st['std']:.1f} ({st['median']:.1f})")
            name = label if stage in ("planner_ms", "prefilter_ms") else f"{label} [{solver}]"
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    md = "\n".join(lines) + "\n"
    (out / "timing.md").write_text(md)
    (out / "timing.json").write_text(json.dumps(table, indent=2) + "\n")
    from .plotting import plot_timing
    for solver in solvers:
        plot_timing(table, solver, out / f"timing_{solver}.png")
    return {"markdown": md, "table": table, "results": results}


def run_prefilter_rank(trials: int, agent_counts, out: Path, workers: int = 1, scheduler=None,
                       resume=False, progress=True, overrides=()) -> dict:
    """Experiment 1: prefilter off, the OCP solved open loop (T steps) for every joint
    combination; the rank, in the prefilter's order, of the lowest-cost one."""
    out = Path(out)
    jobs = [{"kind": "prefilter-rank", "controller": "homotopy", "agents": n, "seed": t}
            for n in agent_counts for t in range(trials)]
    results = execute(jobs, out / "results.jsonl", workers, scheduler, resume, progress, "prefilter-rank", overrides)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    report = {}
    fig, axes = plt.subplots(1, len(agent_counts), figsize=(5 * len(agent_counts), 4), squeeze=False)
    for ax, n in zip(axes.flat, agent_counts):
        ranks = [r["best_rank"] for r in results if r["job"]["agents"] == n and r["status"] == "ok"
                 and r.get("best_rank")]
        valid = [r["num_valid"] for r in results if r["job"]["agents"] == n and r["status"] == "ok"]
        report[n] = {"trials": len(valid), "max_rank": max(ranks) if ranks else None,
                     "histogram": {str(k): ranks.count(k) for k in sorted(set(ranks))},
                     "mean_num_valid": float(np.mean(valid)) if valid else None}
        if ranks:
            ax.hist(ranks, bins=np.arange(0.5, max(ranks) + 1.5, 1.0), rwidth=0.8)
        ax.set_title(f"{n} agents: max rank {report[n]['max_rank']}")
        ax.set_xlabel("prefilter rank of the lowest-cost combination")
        ax.set_ylabel("trials")
    fig.tight_layout()
    fig.savefig(out / "prefilter_rank.png", dpi=110)
    plt.close(fig)
    lines = ["| N | trials | mean abs(Pi_valid) | max rank of the best | histogram rank:count |", "|---|---|---|---|---|"]
    for n, s in report.items():
        hist = ", ".join(f"{k}:{v}" for k, v in s["histogram"].items())
        mv = f"{s['mean_num_valid']:.1f}" if s["mean_num_valid"] is not None else "-"
        lines.append(f"| {n} | {s['trials']} | {mv} | {s['max_rank']} | {hist} |")
    md = "\n".join(lines) + "\n"
    (out / "prefilter_rank.md").write_text(md)
    (out / "prefilter_rank.json").write_text(json.dumps(report, indent=2) + "\n")
    return {"markdown": md, "report": report, "results": results}


# --------------------------------------------------------------------------------------
# Walkers who never yield (issue 16)
# --------------------------------------------------------------------------------------

WALKER_VARIANTS = (  # (label, controller, overrides)
    ("homotopy", "homotopy", ()),
    ("homotopy, walker a player (paper)", "homotopy", ("prediction.mode=player",)),
    ("baseline", "baseline", ()),
    ("baseline, walker a player", "baseline", ("prediction.mode=player",)),
    ("nh-orca", "nh-orca", ()),
)


def variant_jobs(trials: int, variants, scenario: dict, solver=None, overrides=(), first_seed: int = 0,
                 time_limit=None) -> list:
    """One job per (seed, variant) on the scenarios ``scenario`` names ({"walkers": True} or
    {"agents": N}); a variant's own overrides come before the sweep's."""
    return [{"kind": "run", "agents": 0, **scenario, "seed": first_seed + t, "controller": c,
             "variant": label, "time_limit": time_limit, **({"solver": solver} if solver else {}),
             **({"set": ";".join([*sets, *overrides])} if sets or overrides else {})}
            for t in range(trials) for label, c, sets in variants]


def walker_jobs(trials: int, variants=WALKER_VARIANTS, solver=None, overrides=(), first_seed: int = 0,
                time_limit=None) -> list:
    """The walkers benchmark's jobs (``variant_jobs``)."""
    return variant_jobs(trials, variants, {"walkers": True}, solver, overrides, first_seed, time_limit)


def walkers_summary(results: list, variants=WALKER_VARIANTS) -> dict:
    """Per variant: runs, success, timeouts, collisions (with walkers, caused by a robot,
    between robots), closest approach to a walker, completion time; and per walker kind."""
    from .scenarios import WALKER_KINDS

    summary = {}
    for label, _, _ in variants:
        runs = [r for r in results if r["job"].get("variant") == label]
        ok = [r for r in runs if r["status"] == "ok"]
        m = [r["metrics"] for r in ok]
        robots = [a for x in m for a in _robots(x)]
        per_kind = {}
        for kind_index, kind in enumerate(WALKER_KINDS):
            mk = [r["metrics"] for r in ok if r["job"]["seed"] % len(WALKER_KINDS) == kind_index]
            per_kind[kind] = {"runs": len(mk), "success": sum(x["success"] for x in mk),
                              "walker_collisions": sum(x["walker_collisions"] for x in mk)}
        walker_d = [x["min_walker_distance"] for x in m if x["min_walker_distance"] is not None]
        summary[label] = {
            "runs": len(runs), "crashes": len(runs) - len(ok),
            "success": sum(x["success"] for x in m),
            "timeouts": sum(not all(a["reached"] for a in _robots(x)) for x in m),
            "walker_collisions": sum(x["walker_collisions"] for x in m),
            "robot_caused_collisions": sum(x["robot_caused_collisions"] for x in m),
            "runs_with_collisions": sum(x["collisions"] > 0 for x in m),
            "robot_robot_collisions": sum(x["collisions"] - x["walker_collisions"] for x in m),
            "min_walker_distance": _mean_std(walker_d),
            "closest_walker_distance": min(walker_d) if walker_d else None,
            "completion_time": _mean_std(a["completion_time"] for a in robots if a["reached"]),
            "safety_stops": sum(sum(x.get("safety_stops", {}).values()) for x in m),
            "per_kind": per_kind,
        }
    return summary


def walkers_markdown(summary: dict, trials: int) -> str:
    lines = [f"Walkers who never yield: {trials} seeded scenarios (2-4 robots, one walker at 0.2-0.45 m/s)", "",
             "| controller | success | timeouts | collisions with the walker (robot caused) | "
             "robot-robot collisions | min distance to the walker [m], mean ± std (closest) | "
             "completion time [s] | safety stops | crashes |",
             "|---|---|---|---|---|---|---|---|---|"]
    for label, s in summary.items():
        d = s["min_walker_distance"]
        dist = "-" if d["mean"] is None else f"{d['mean']:.2f} ± {d['std']:.2f} ({s['closest_walker_distance']:.2f})"
        lines.append(f"| {label} | {s['success']}/{s['runs']} | {s['timeouts']} | "
                     f"{s['walker_collisions']} ({s['robot_caused_collisions']}) | {s['robot_robot_collisions']} | "
                     f"{dist} | {_fmt(s['completion_time'])} | {s['safety_stops']} | {s['crashes']} |")
    kinds = next(iter(summary.values()))["per_kind"] if summary else {}
    lines += ["", "Per walker kind, success (collisions with the walker):", "",
              "| controller | " + " | ".join(kinds) + " |", "|---|" + "---|" * len(kinds)]
    for label, s in summary.items():
        lines.append(f"| {label} | " + " | ".join(
            f"{k['success']}/{k['runs']} ({k['walker_collisions']})" for k in s["per_kind"].values()) + " |")
    return "\n".join(lines) + "\n"


def run_walkers(trials: int, out: Path, workers: int = 1, scheduler=None, resume=False,
                progress=True, solver=None, overrides=(), variants=WALKER_VARIANTS, first_seed: int = 0,
                time_limit=None) -> dict:
    """``homogame benchmark walkers``: every variant on ``trials`` seeded walker scenarios
    (``scenarios.walker_scenario``); a table and the runs, resumable and parallel."""
    out = Path(out)
    jobs = walker_jobs(trials, variants, solver, overrides, first_seed, time_limit)
    for j in jobs[:len(variants)]:
        j["keep_trajectory"] = True
    results = execute(jobs, out / "results.jsonl", workers, scheduler, resume, progress, "walkers")
    summary = walkers_summary(results, variants)
    md = walkers_markdown(summary, trials)
    (out / "walkers.md").write_text(md)
    (out / "walkers.json").write_text(json.dumps({"trials": trials, "summary": summary,
                                                  "complete": len(results) == len(jobs)}, indent=2) + "\n")
    firsts = [r for r in results if r.get("trajectory") and r["status"] == "ok"]
    if firsts:
        _plot_stored_trajectories(firsts, out / "walkers_trajectories.png",
                                  lambda r: f"{r['job']['variant']} (seed {r['job']['seed']})")
    return {"markdown": md, "summary": summary, "results": results}


# --------------------------------------------------------------------------------------
# Ablations (issue 15): what each departure from the paper changes, paired with the baseline
# --------------------------------------------------------------------------------------

PAPER = tuple(preset_assignments(REPO_DIAGRAMS / "presets" / "paper.yaml"))  # --preset paper
ABLATION_VARIANTS = (  # (label, controller, overrides)
    ("baseline", "baseline", ()),
    ("paper", "homotopy", PAPER),
    ("paper + predicted planner", "homotopy", (*PAPER, "planner.others=predicted")),
    ("paper + arrival selection", "homotopy", (*PAPER, "homotopy.selection=arrival")),
    ("paper + free candidate", "homotopy", (*PAPER, "homotopy.free_candidate=true")),
    ("paper, no retry from references", "homotopy", (*PAPER, "homotopy.retry_failed=false")),
    ("ours without the predicted planner", "homotopy", ("planner.others=snapshot",)),
    ("ours without arrival selection", "homotopy", ("homotopy.selection=potential",)),
    ("ours without the free candidate", "homotopy", ("homotopy.free_candidate=false",)),
    ("ours without the NH-ORCA escape", "homotopy", ("game.fallback=brake",)),
    ("ours without the roundabout", "homotopy", ("homotopy.roundabout=false",)),
    ("ours with the top-speed recovery ramp", "homotopy", ("game.recovery_ramp=top-speed",)),
    ("ours without the conflict delay", "homotopy", ("homotopy.conflict_delay=false",)),
    ("ours", "homotopy", ()),
)


def _paired_rows(results: list, reference: str, variants) -> list:
    """Per variant, against ``reference`` on the seeds both finished with success: completion
    time and path length per agent, mean inter-agent distance per run."""
    by = {}
    for r in results:
        if r["status"] == "ok":
            by.setdefault(r["job"]["variant"], {})[r["job"]["seed"]] = r["metrics"]
    ref = by.get(reference, {})
    rows = []
    for label, _, _ in variants:
        mine = by.get(label, {})
        seeds = [k for k in sorted(set(mine) & set(ref)) if mine[k]["success"] and ref[k]["success"]]

        def agents(m, field):
            return np.array([a[field] for k in seeds for a in _robots(m[k])], float)

        finished = [a for m in mine.values() for a in _robots(m) if a["reached"]]
        row = {"label": label, "runs": len(mine), "success": sum(m["success"] for m in mine.values()),
               "collisions": sum(m["collisions"] for m in mine.values()),
               "collision_runs": sum(m["collisions"] > 0 for m in mine.values()),
               "timeouts": sum(not all(a["reached"] for a in _robots(m)) for m in mine.values()),
               "failure_ticks": sum(m["solver_failures"] for m in mine.values()), "paired": len(seeds),
               "all_completion_time": _mean_std(a["completion_time"] for a in finished),
               "all_completion_times": [a["completion_time"] for a in finished],
               "min_distance_all": _mean_std(m["min_inter_agent_distance"] for m in mine.values()),
               "mean_distance_all": _mean_std(m["mean_inter_agent_distance"] for m in mine.values())}
        for field in ("completion_time", "path_length"):
            a, b = agents(mine, field), agents(ref, field)
            row[field] = float(a.mean()) if a.size else None
            row[field + "_%"] = 100 * (a.mean() / b.mean() - 1) if a.size else None
        a = np.array([mine[k]["mean_inter_agent_distance"] for k in seeds], float)
        b = np.array([ref[k]["mean_inter_agent_distance"] for k in seeds], float)
        row["mean_distance"] = float(a.mean()) if a.size else None
        row["mean_distance_%"] = 100 * (a.mean() / b.mean() - 1) if a.size else None
        rows.append(row)
    return rows


def ablations_markdown(rows: list, trials: int, agents: int, reference: str = "baseline") -> str:
    lines = [f"Ablations: {trials} seeded crossings of {agents} robots; paired against the {reference} "
             "game on the seeds both finished", "",
             "| variant | success | collisions | failure ticks | completion time [s] (vs baseline) | "
             "path length [m] (vs baseline) | mean inter-agent distance [m] (vs baseline) |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        def val(field):
            return "-" if r[field] is None else f"{r[field]:.2f} ({_pct(r[field + '_%'])})"
        lines.append(f"| {r['label']} | {r['success']}/{r['runs']} | {r['collisions']} | {r['failure_ticks']} | "
                     f"{val('completion_time')} | {val('path_length')} | {val('mean_distance')} |")
    return "\n".join(lines) + "\n"


def run_ablations(trials: int, agents: int, out: Path, workers: int = 1, scheduler=None, resume=False,
                  progress=True, solver=None, overrides=(), first_seed: int = 0, time_limit=None,
                  variants=ABLATION_VARIANTS) -> dict:
    """``homogame benchmark ablations``: the paper's configuration, ours, and each of our
    departures added to the paper's or taken from ours, paired with the baseline game."""
    out = Path(out)
    jobs = variant_jobs(trials, variants, {"agents": agents}, solver, overrides, first_seed, time_limit)
    results = execute(jobs, out / "results.jsonl", workers, scheduler, resume, progress, "ablations")
    rows = _paired_rows(results, "baseline", variants)
    md = ablations_markdown(rows, trials, agents)
    (out / "ablations.md").write_text(md)
    (out / "ablations.json").write_text(json.dumps({"trials": trials, "agents": agents, "rows": rows,
                                                    "complete": len(results) == len(jobs)}, indent=2) + "\n")
    return {"markdown": md, "rows": rows, "results": results}


# --------------------------------------------------------------------------------------
# Table I at several N and the congestion curve (issue 15)
# --------------------------------------------------------------------------------------

CONGESTION_VARIANTS = (
    ("homotopy", "homotopy", ()),
    ("baseline", "baseline", ()),
    ("nh-orca", "nh-orca", ()),
    ("paper", "homotopy", PAPER),
)


def congestion_markdown(per_n: dict, trials: dict) -> str:
    """Table I per N: every variant over all its runs, and paired against the baseline."""
    lines = []
    for n, rows in per_n.items():
        lines += [f"N = {n}: {trials[n]} seeded crossings (paired: against the baseline, per agent, on the "
                  "seeds both finished)", "",
                  "| controller | success | collision runs | timeouts | failure ticks | completion time [s] | "
                  "min / mean inter-agent distance [m] | paired: completion time | path length | "
                  "mean inter-agent distance |", "|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            lines.append(f"| {r['label']} | {r['success']}/{r['runs']} | {r['collision_runs']} | {r['timeouts']} | "
                         f"{r['failure_ticks']} | {_fmt(r['all_completion_time'])} | "
                         f"{_fmt(r['min_distance_all'])} / {_fmt(r['mean_distance_all'])} | "
                         f"{_pct(r['completion_time_%'])} | {_pct(r['path_length_%'])} | {_pct(r['mean_distance_%'])} |")
        lines.append("")
    return "\n".join(lines)


def plot_congestion(per_n: dict, path: Path) -> Path:
    """Mean completion time against N per controller, with the spread (interquartile range of
    the agents' completion times) and the success rate."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ns = sorted(per_n)
    labels = [r["label"] for r in per_n[ns[0]]]
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    for m, label in enumerate(labels):
        rows = [next(r for r in per_n[n] if r["label"] == label) for n in ns]
        mean = [r["all_completion_time"]["mean"] or np.nan for r in rows]
        q = [np.percentile(r["all_completion_times"], [25, 75]) if r["all_completion_times"] else [np.nan] * 2
             for r in rows]
        x = np.array(ns) + 0.06 * (m - (len(labels) - 1) / 2)
        ax.errorbar(x, mean, yerr=np.abs(np.array(q).T - mean), marker="o", capsize=4, label=label)
        ax2.plot(ns, [100.0 * r["success"] / max(r["runs"], 1) for r in rows], marker="o", label=label)
    ax.set_xlabel("robots N")
    ax.set_ylabel("completion time [s] (mean, bars: interquartile)")
    ax.set_title("congestion: time to the goal against N")
    ax2.set_xlabel("robots N")
    ax2.set_ylabel("success [%]")
    ax2.set_title("runs where every robot arrived, no collision")
    for a in (ax, ax2):
        a.set_xticks(ns)
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def run_congestion(trials: dict, out: Path, workers: int = 1, scheduler=None, resume=False,
                   progress=True, solver=None, overrides=(), time_limit=None,
                   variants=CONGESTION_VARIANTS) -> dict:
    """``homogame benchmark congestion``: Table I at each N of ``trials`` ({N: trials}) for
    every variant (ours, the baseline, NH-ORCA, the paper's), paired against the baseline,
    and the congestion curve (``congestion.png``)."""
    out = Path(out)
    jobs = [j for n, t in trials.items()
            for j in variant_jobs(t, variants, {"agents": n}, solver, overrides, 0, time_limit)]
    results = execute(jobs, out / "results.jsonl", workers, scheduler, resume, progress, "congestion")
    per_n = {n: _paired_rows([r for r in results if r["job"]["agents"] == n], "baseline", variants)
             for n in trials}
    md = congestion_markdown(per_n, trials)
    (out / "congestion.md").write_text(md)
    (out / "congestion.json").write_text(json.dumps({"trials": {str(n): t for n, t in trials.items()},
                                                     "rows": {str(n): r for n, r in per_n.items()},
                                                     "complete": len(results) == len(jobs)}, indent=2) + "\n")
    plot_congestion(per_n, out / "congestion.png")
    return {"markdown": md, "rows": per_n, "results": results}


# --------------------------------------------------------------------------------------
# Paired comparison of two sweeps (e.g. SNOPT vs SQP-RTI Table I)
# --------------------------------------------------------------------------------------


def paired_comparison(dir_a: Path, dir_b: Path, controller: str = "homotopy",
                      controller_b: str | None = None) -> str:
    """Markdown: B against A on the seeds both ran (``controller`` in A, ``controller_b``,
    default the same, in B: the folders may be one sweep), path length and completion time
    over the agents of runs both finished (the fair way to compare modes that time out
    differently), mean inter-agent distance over those runs. In a sweep of variants
    (congestion, walkers, ablations) a name is a variant's label ("paper", "homotopy")."""
    controller_b = controller_b or controller

    def runs(d, name):
        out = {}
        for r in load_results(Path(d) / "results.jsonl").values():
            if r.get("status") == "ok" and (r["job"].get("variant") or r["job"]["controller"]) == name:
                out[(r["job"].get("agents"), r["job"]["seed"])] = r["metrics"]
        return out

    a, b = runs(dir_a, controller), runs(dir_b, controller_b)
    seeds = sorted(set(a) & set(b))
    if not seeds:
        raise ValueError(f"no {controller}/{controller_b} runs in common between {dir_a} and {dir_b}")
    both = [k for k in seeds if a[k]["success"] and b[k]["success"]]

    def column(m, field):
        return np.array([x[field] for k in both for x in m[k]["agents"] if not x["scripted"]], float)

    name = controller if controller_b == controller else f"{controller_b} (B) against {controller} (A)"
    lines = [f"{name}: {dir_b} against {dir_a}, {len(seeds)} common runs, "
             f"{len(both)} finished by both", "",
             "| | A | B | B vs A | median per-agent B - A |", "|---|---|---|---|---|",
             f"| success | {sum(a[k]['success'] for k in seeds)} | {sum(b[k]['success'] for k in seeds)} | | |",
             f"| collisions | {sum(a[k]['collisions'] for k in seeds)} | {sum(b[k]['collisions'] for k in seeds)} | | |"]
    for field, unit in (("path_length", "m"), ("completion_time", "s")):
        va, vb = column(a, field), column(b, field)
        if va.size:
            lines.append(f"| {field} [{unit}] | {va.mean():.3f} | {vb.mean():.3f} | "
                         f"{100 * (vb.mean() / va.mean() - 1):+.1f} % | {np.median(vb - va):+.3f} |")
    runs_a = np.array([a[k].get("mean_inter_agent_distance") for k in both], float)
    runs_b = np.array([b[k].get("mean_inter_agent_distance") for k in both], float)
    if runs_a.size and np.all(np.isfinite(runs_a)) and np.all(np.isfinite(runs_b)):
        lines.append(f"| mean_inter_agent_distance [m], per run | {runs_a.mean():.3f} | {runs_b.mean():.3f} | "
                     f"{100 * (runs_b.mean() / runs_a.mean() - 1):+.1f} % | {np.median(runs_b - runs_a):+.3f} |")
    return "\n".join(lines)
