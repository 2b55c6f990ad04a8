"""The ``homogame`` command line.

Bad input (a scenario file that does not load, a bad option) gets a one-line error and exit
code 2, never a traceback. Outputs are written in order of value: metrics and trajectories
first, plots last, so a failing plot loses nothing already computed.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
from pathlib import Path

from . import interrupt
from .config import CONTROLLERS, DEFAULT_SCENARIO, REPO_DIAGRAMS, ScenarioError, load_scenario, shipped_file
from .config import scenario_path as resolve_scenario
SEEDED_BENCHMARKS = ("table1", "stress", "walkers", "ablations")  # benchmark --first-seed
RENDERED_FORMATS = ("png", "svg", "pdf")  # homogame diagram --out: drawn by Graphviz's dot
PRESET_HELP = ("apply a named configuration from diagrams/presets/ (or a file) before any --set, "
               "e.g. paper: the method as published")


def _seeded(args) -> bool:
    """``run`` of a seeded benchmark scenario: --seed, --agents or --walkers (seed 0 and 3
    agents unless said otherwise, filled into ``args``), never beside a scenario file."""
    flags = [f for f, given in (("--seed", getattr(args, "seed", None) is not None),
                                ("--agents", getattr(args, "agents", None) is not None),
                                ("--walkers", getattr(args, "walkers", False))) if given]
    if flags and args.scenario:
        raise ScenarioError(f"{flags[0]}: give a scenario file or --seed/--agents/--walkers, not both")
    if getattr(args, "walkers", False) and args.agents is not None:
        raise ScenarioError(f"--agents: a --walkers scenario sets its own robots (2-4), got --agents {args.agents}")
    if flags and args.seed is None:
        args.seed = 0
    if flags and not getattr(args, "walkers", False) and args.agents is None:
        args.agents = 3
    return bool(flags)


def scenario_stem(args) -> str:
    """The name a run's output folder starts with: the file's stem, or the seeded scenario's."""
    if not _seeded(args):
        return resolve_scenario(args.scenario).stem
    return f"walkers_seed{args.seed}" if args.walkers else f"random{args.agents}_seed{args.seed}"


def _load(args):
    if _seeded(args):
        from .scenarios import random_scenario, walker_scenario
        if not args.walkers and args.agents < 2:
            raise ScenarioError(f"--agents: need at least 2 agents, got {args.agents}")
        scenario = (walker_scenario(args.seed) if args.walkers
                    else random_scenario(args.agents, args.seed))
        if getattr(args, "controller", None):
            scenario.controller = args.controller
        return _overridden(scenario, args)
    scenario = load_scenario(resolve_scenario(args.scenario))
    if getattr(args, "controller", None):
        scenario.controller = args.controller
    return _overridden(scenario, args)


def resolve_preset(spec: str) -> Path:
    """A preset file, or the name of one in ``diagrams/presets/`` (with or without .yaml)."""
    path = shipped_file(spec, (REPO_DIAGRAMS / "presets",))
    if path.exists():
        return path
    known = ", ".join(sorted(p.stem for p in (REPO_DIAGRAMS / "presets").glob("*.yaml")))
    raise ScenarioError(f"--preset: no preset {spec!r} (known: {known})")


def overrides(args) -> list[str]:
    """The command line's assignments: its ``--preset``'s, then each ``--set SECTION.FIELD=VALUE``."""
    from .config import preset_assignments
    preset = getattr(args, "preset", None)
    return (preset_assignments(resolve_preset(preset)) if preset else []) + list(getattr(args, "set", None) or [])


def _overridden(scenario, args):
    """The scenario with the command line's ``--preset`` and ``--set`` applied."""
    from .config import apply_overrides
    return apply_overrides(scenario, overrides(args))


def _run_and_save(scenario, out: Path, name: str, mcap: Path | None = None, hardware: bool = False,
                  scene=None, realtime_rate: float = 0.0):
    """Simulate (or, ``hardware``, run on the robots of ``scenario.plant``); write the run's
    files (``run_files.write_run``, before any plot); print the table."""
    from .diagram import run_scenario
    from .metrics import compute_metrics, format_metrics_table
    from .run_files import write_run

    out.mkdir(parents=True, exist_ok=True)
    result = run_scenario(scenario, out, mcap, hardware=hardware, scene=scene, realtime_rate=realtime_rate)
    result.name = name
    metrics = compute_metrics(result)
    write_run(result, metrics, out)
    print(format_metrics_table(metrics))
    return result


def _start_scene(scenario, live: bool):
    """A ``RunScene`` on a new Meshcat server (127.0.0.1); ``live``: say where to look."""
    from .meshcat_view import RunScene

    try:
        scene = RunScene(scenario)
    except RuntimeError as exc:  # e.g. no free port from 7000 to 7099
        raise ScenarioError(f"Meshcat: cannot start a server on 127.0.0.1: {' '.join(str(exc).split())}") from None
    if live:
        print(f"homogame: Meshcat at {scene.meshcat.web_url()} (open it in a browser)", file=sys.stderr, flush=True)
    return scene


def _output_file(flag: str, value: str | None, formats=None) -> Path | None:
    """``value`` as the path of a file to write, checked before any work is done: not a
    folder, and (``formats``) one of those suffixes."""
    if value is None:
        return None
    path = Path(value)
    if path.is_dir():
        raise ScenarioError(f"{flag}: {value} is a folder; give a file name")
    if formats is not None and path.suffix.lower().lstrip(".") not in formats:
        raise ScenarioError(f"{flag}: cannot write {path.suffix or 'a file without a suffix'} "
                            f"({value}); one of {', '.join('.' + f for f in sorted(formats))}")
    return path


def _figure_formats() -> set:
    """The suffixes matplotlib can write."""
    from matplotlib.backend_bases import FigureCanvasBase
    return set(FigureCanvasBase.get_supported_filetypes())


def _save_scene(scene, page: Path | None) -> list[Path]:
    """Write the replay page to ``page`` (else hand the replay to the live viewer)."""
    if page is None:
        scene.publish()
        return []
    try:
        page.parent.mkdir(parents=True, exist_ok=True)
        page.write_text(scene.html())
    except OSError as exc:
        raise ScenarioError(f"--html: cannot write {page}: {exc.strerror or exc}") from None
    return [page]


def _hold_scene(scene, live: bool) -> None:
    """``live`` (on a terminal): keep Meshcat up with the replay until Enter."""
    if live and sys.stdin.isatty():
        print(f"homogame: the replay is in Meshcat at {scene.meshcat.web_url()}; Enter closes it",
              file=sys.stderr, flush=True)
        try:
            input()
        except (EOFError, KeyboardInterrupt):
            pass


def cmd_run(args) -> int:
    from .plotting import animate_trajectories, plot_trajectories

    if args.sim and (args.hardware or args.plant):
        raise ScenarioError("--sim: give --sim or --hardware/--plant, not both")
    scenario = _load(args)
    stem = scenario_stem(args)
    hardware = bool(args.hardware or args.plant)
    if hardware and scenario.plant is None:
        raise ScenarioError(f"--{'plant' if args.plant else 'hardware'}: the scenario has no plant section")
    if args.plant:
        host, _, port = args.plant.rpartition(":")
        if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
            raise ScenarioError(f"--plant: expected HOST:PORT, got {args.plant!r}")
        scenario.plant.host, scenario.plant.port = host, int(port)
    if scenario.plant is not None and not hardware:
        if not args.sim:
            print(f"homogame: {stem} has a plant section: simulating it (--hardware drives the robots "
                  f"at {scenario.plant.host}:{scenario.plant.port}, --plant HOST:PORT another server)",
                  file=sys.stderr)
        scenario.plant = None
    if args.realtime_rate is not None and (not args.realtime_rate >= 0 or math.isinf(args.realtime_rate)
                                           or hardware):
        raise ScenarioError(f"--realtime-rate: must be a number >= 0, got {args.realtime_rate:g}" if not hardware
                            else "--realtime-rate: a run on the robots goes at their pace (plant.realtime_rate)")
    rate = args.realtime_rate if args.realtime_rate is not None else (1.0 if args.meshcat else 0.0)
    out = Path(args.out or f"out/{stem}_{scenario.controller}{'_hardware' if hardware else ''}")
    mcap = _output_file("--mcap", args.mcap)
    page = _output_file("--html", args.html)
    where = (f"on the robots at {scenario.plant.host}:{scenario.plant.port}" if hardware
             else f"simulating {scenario.simulation.time_limit:g} s at most"
             + (f" at {rate:g}x real time" if rate > 0 else ""))
    scene = _start_scene(scenario, args.meshcat) if args.meshcat or args.html else None
    with interrupt.sigint_requests_stop():  # from here on, Ctrl-C ends the run and keeps it
        print(f"homogame: {stem}, {scenario.controller}, {where}; Ctrl-C stops", file=sys.stderr, flush=True)
        result = _run_and_save(scenario, out, stem, mcap, hardware, scene, rate)
    written = [out / "metrics.json", out / "trajectories.csv", out / "scenario.yaml"]
    if hardware:
        written.append(out / scenario.plant.log)
    elif mcap is not None:
        written.append(mcap)
    if scene is not None:  # before the figures: a page already recorded is not lost
        written += _save_scene(scene, page)
    written.append(plot_trajectories(result, out / "trajectories.png"))
    if args.gif:
        written.append(animate_trajectories(result, out / "trajectories.gif"))
    print("wrote " + ", ".join(str(p) for p in written))
    if scene is not None:
        _hold_scene(scene, args.meshcat and result.termination != "interrupted")
    if result.termination == "interrupted":
        sent = "zeros were sent; " if hardware else ""
        print(f"homogame: interrupted; {sent}the files above hold the run so far", file=sys.stderr)
        return 130
    return 0


def cmd_rig(args) -> int:
    """Serve a FakeJackalLab for the scenario's plant: rehearse a hardware run offline."""
    import time

    from .hardware.rig import FakeJackalLab

    scenario = _load(args)
    if scenario.plant is None:
        raise ScenarioError("plant: the scenario has no plant section to stand in for")
    lab = FakeJackalLab.from_scenario(scenario, port=args.port if args.port is not None
                                      else scenario.plant.port, fresh_sessions=True)
    lab.host = args.host
    try:
        lab.start()
    except OSError as exc:
        print(f"homogame: error: rig: cannot listen on {args.host}:{lab.port}: "
              f"{exc.strerror or exc}", file=sys.stderr)
        return 1
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    try:
        print(f"rosbridge test lab on ws://{lab.host}:{lab.port} with "
              f"{', '.join(scenario.agent_names)}; each run starts from the scenario's starts; "
              f"Ctrl-C stops", flush=True)
        sessions = 0
        while True:
            time.sleep(0.2)
            if lab.sessions != sessions:
                sessions = lab.sessions
                print(f"run {sessions}: {'connected' if sessions == 1 else 'robots back at their starts'}",
                      flush=True)
    finally:
        lab.stop()


def cmd_compare(args) -> int:
    import copy

    from .plotting import plot_comparison

    scenario = _load(args)
    path = resolve_scenario(args.scenario)
    out = Path(args.out or f"out/{path.stem}_compare")
    results = []
    for controller in args.controllers:
        s = copy.deepcopy(scenario)
        s.controller = controller
        print(f"== {controller}")
        results.append(_run_and_save(s, out / controller, path.stem))
        if results[-1].termination == "interrupted":
            print(f"homogame: interrupted; {out / controller} holds that run so far", file=sys.stderr)
            return 130
    figure = plot_comparison(results, out / "comparison.png")
    print(f"wrote {figure} and {', '.join(str(out / c / 'metrics.json') for c in args.controllers)}")
    return 0


def cmd_plot(args) -> int:
    """Redraw a saved run's figure (and GIF) from its files."""
    from .plotting import animate_trajectories, plot_trajectories
    from .run_files import load_run

    result = load_run(args.run_dir)
    out = _output_file("--out", args.out, _figure_formats()) or Path(args.run_dir) / "trajectories.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    written = [plot_trajectories(result, out)]
    if args.gif:
        written.append(animate_trajectories(result, out.with_suffix(".gif")))
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def cmd_replay(args) -> int:
    """A saved run's replay page (Meshcat's recording of its trajectories)."""
    from .run_files import load_run
    from .view import tick_view

    page = _output_file("--html", args.html) or Path(args.run_dir) / "replay.html"
    result = load_run(args.run_dir)
    scene = _start_scene(result.scenario, args.meshcat)
    for t, states in zip(result.times, result.states):
        scene.draw(tick_view(result.scenario, t, states))
    print("wrote " + ", ".join(str(p) for p in _save_scene(scene, page)))
    _hold_scene(scene, args.meshcat)
    return 0


def cmd_diagram(args) -> int:
    from .diagram import build_diagram

    scenario = _load(args)
    fleet = None
    if scenario.plant is not None:  # the hardware diagram, built without connecting
        from .hardware.fleet import JackalFleet
        fleet = JackalFleet(scenario)
    out = Path(args.out) if args.out else None
    fmt = out.suffix.lower().lstrip(".") if out is not None else ""
    dot = None
    if fmt in RENDERED_FORMATS:
        import shutil
        dot = shutil.which("dot")
        if dot is None:
            raise ScenarioError(f"--out: rendering {out.name} needs Graphviz's dot (apt-get install graphviz); "
                                f"--out FILE.dot writes the text")
    text = build_diagram(scenario, fleet=fleet).diagram.GetGraphvizString()
    if out is None:
        print(text)
        return 0
    out.parent.mkdir(parents=True, exist_ok=True)
    if dot is None:
        out.write_text(text)
    else:
        import subprocess
        done = subprocess.run([dot, f"-T{fmt}", "-o", str(out)], input=text, text=True,
                              capture_output=True)
        if done.returncode != 0:
            print(f"homogame: error: dot -T{fmt}: {done.stderr.strip().splitlines()[-1:] or done.returncode}",
                  file=sys.stderr)
            return 1
    print(f"wrote {out}")
    return 0


MOMENTS = tuple(round(0.05 * k, 2) for k in range(19))  # homotopy: progress tried by default, 0 to 0.9


def _plan_at(scenario, progress: float):
    """(positions, HomotopyPlan) with every agent ``progress`` along its straight line, the
    others straight to their goals at v_ref (``planner.others: predicted``)."""
    import numpy as np

    from .homotopy import homotopy_plan, predicted_encounters
    from .scenarios import along_straight_lines

    c = scenario.control
    positions = along_straight_lines(scenario.agents, progress)
    goals = np.array([a.goal for a in scenario.agents])
    seen = predicted_encounters(positions, goals, None, c) if scenario.planner.others == "predicted" else None
    return positions, homotopy_plan(positions, goals, scenario.planner, scenario.prefilter, c.v_ref * c.dt,
                                    c.dt, seen=seen)


def _richest_moment(scenario) -> tuple[float, str]:
    """The first progress of MOMENTS at which the most agents have several classes, and a line
    saying why it was taken."""
    best, best_count = 0.0, -1
    for progress in MOMENTS:
        count = sum(len(paths) >= 2 for paths in _plan_at(scenario, progress)[1].per_agent)
        if count > best_count:
            best, best_count = progress, count
        if count == scenario.num_agents:
            break
    if best_count <= 0:
        return 0.0, (f"no agent has more than one class at any moment along the straight lines "
                     f"(progress 0 to {MOMENTS[-1]:g}): planning at the starts")
    where = "at the starts" if best == 0.0 else f"at --progress {best:g}"
    return best, f"planning {where}, where {best_count} of {scenario.num_agents} agents have several classes"


def cmd_homotopy(args) -> int:
    import json

    from .homotopy import plan_to_dict
    from .homotopy.prefilter import prefilter_top_k, scoring_tables
    from .plotting import plot_homotopy_paths, plot_joint_combinations

    scenario = _load(args)
    out = Path(args.out or f"out/{resolve_scenario(args.scenario).stem}_classes")
    out.mkdir(parents=True, exist_ok=True)
    c = scenario.control
    if args.progress is None:
        args.progress, why = _richest_moment(scenario)
        print(f"homogame: {why} (--progress F to choose)", file=sys.stderr)
    if not 0.0 <= args.progress < 1.0:
        raise ScenarioError(f"--progress: must be in [0, 1), got {args.progress}")
    positions, plan = _plan_at(scenario, args.progress)
    names = scenario.agent_names
    (out / "paths.json").write_text(json.dumps(plan_to_dict(plan, names), indent=1) + "\n")
    for i, paths in enumerate(plan.per_agent):
        print(f"{names[i]}: {len(paths)} classes: " +
              "; ".join(f"{p.signature(names)} {p.length:.2f} m" for p in paths))
    print(f"|Pi_valid| = {plan.num_valid}; planner {plan.planner_ms:.1f} ms, "
          f"prefilter {plan.prefilter_ms:.1f} ms")
    for rank, cand in enumerate(plan.top, 1):
        print(f"top {rank}: score {cand.score:.2f} {cand.signatures(names)}")
    written = [out / "paths.json", plot_homotopy_paths(scenario, positions, plan, out / "classes.png")]
    if plan.num_valid < 2:
        print("homogame: one joint combination only: no ranking figure", file=sys.stderr)
    elif plan.top:
        tables = scoring_tables(plan.per_agent, scenario.prefilter, c.dt)
        worst = prefilter_top_k(plan.per_agent, scenario.prefilter, c.dt, k=1, worst=True, tables=tables)
        index = args.index if args.index is not None else scenario.prefilter.resample_points // 2
        if not 0 <= index < scenario.prefilter.resample_points:
            raise ScenarioError(f"--index: must be in 0..{scenario.prefilter.resample_points - 1}, got {index}")
        written.append(plot_joint_combinations(
            scenario, [plan.top[0], worst[0]], ["best-ranked", "worst-ranked"], tables.times,
            index, c.dt, out / "ranking.png"))
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def cmd_bench_planner(args) -> int:
    from .benchmarks import bench_planner, format_planner_table, write_json

    if args.trials < 1:
        raise ScenarioError(f"--trials: must be positive, got {args.trials}")
    if any(n < 2 for n in args.agents):
        raise ScenarioError(f"--agents: need at least 2 agents, got {args.agents}")
    result = bench_planner(args.agents, args.trials)
    print(format_planner_table(result))
    if args.json:
        write_json(result, args.json)
        print(f"wrote {args.json}")
    return 0


def _variants_of(variants, controllers):
    """The sweep's variants (label, controller, overrides) that ``controllers`` run."""
    return tuple(v for v in variants if v[1] in controllers)


def cmd_benchmark(args) -> int:
    from . import evaluation

    args.trials_all, args.trials = args.trials, args.trials[0]
    if min(args.trials_all) < 1:
        raise ScenarioError(f"--trials: must be positive, got {args.trials_all}")
    if args.workers < 1:
        raise ScenarioError(f"--workers: must be positive, got {args.workers}")
    if args.first_seed != 0 and args.which not in SEEDED_BENCHMARKS:
        raise ScenarioError(f"--first-seed: only {', '.join(SEEDED_BENCHMARKS)} take it, "
                            f"not {args.which}; got {args.first_seed}")
    if any(n < 2 for n in args.agents):
        raise ScenarioError(f"--agents: need at least 2 agents, got {args.agents}")
    out = Path(args.out or f"out/benchmark_{args.which}")
    assignments = overrides(args)
    common = dict(workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                  overrides=assignments)
    if assignments:  # a bad assignment is reported once, here, not as a crash per run
        from .config import Scenario, apply_overrides
        from .scenarios import random_agents
        apply_overrides(Scenario(agents=random_agents(3, 0)), assignments)
    if args.which in ("table1", "stress", "irrational", "walkers", "ablations", "congestion") and args.solver:
        common["solver"] = args.solver
    if args.which == "table1":
        r = evaluation.run_table1(args.trials, args.agents[0], out, controllers=args.controllers,
                                  time_limit=args.time_limit, first_seed=args.first_seed, **common)
    elif args.which == "irrational":
        r = evaluation.run_irrational(resolve_scenario("irrational_crossing"), out,
                                      controllers=args.controllers, **common)
    elif args.which == "stress":
        r = evaluation.run_stress(args.trials, args.agents, out, time_limit=args.time_limit,
                                  first_seed=args.first_seed, **common)
    elif args.which == "timing":
        r = evaluation.run_timing(args.trials, args.agents, out, time_limit=args.time_limit or 10.0,
                                  solvers=args.solvers, **common)
    elif args.which == "congestion":
        counts = args.trials_all if len(args.trials_all) > 1 else args.trials_all * len(args.agents)
        if len(counts) != len(args.agents):
            raise ScenarioError(f"--trials: one count for every N, or one for all; got {args.trials_all} "
                                f"for --agents {args.agents}")
        r = evaluation.run_congestion(dict(zip(args.agents, counts)), out, time_limit=args.time_limit,
                                      variants=_variants_of(evaluation.CONGESTION_VARIANTS, args.controllers),
                                      **common)
    elif args.which == "ablations":
        r = evaluation.run_ablations(args.trials, args.agents[0], out, first_seed=args.first_seed,
                                     time_limit=args.time_limit, **common)
    elif args.which == "walkers":
        r = evaluation.run_walkers(args.trials, out, first_seed=args.first_seed, time_limit=args.time_limit,
                                   variants=_variants_of(evaluation.WALKER_VARIANTS, args.controllers), **common)
    else:
        r = evaluation.run_prefilter_rank(args.trials, args.agents, out, **common)
    print(r["markdown"])
    print(f"results in {out}")
    return 0


def cmd_paired(args) -> int:
    from .evaluation import paired_comparison

    for d in (args.a, args.b):
        if not (Path(d) / "results.jsonl").exists():
            raise ScenarioError(f"paired: no results.jsonl in {d!r}")
    try:
        print(paired_comparison(Path(args.a), Path(args.b), args.controller, args.against))
    except ValueError as exc:
        raise ScenarioError(f"paired: {exc}") from None
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="homogame",
        description="Homotopy-guided potential games for congestion-aware navigation (Drake).")
    sub = parser.add_subparsers(dest="command", required=True)
    scenario_help = (f"scenario YAML file, or the name of one in diagrams/ "
                     f"(default: {DEFAULT_SCENARIO})")

    run = sub.add_parser("run", help="simulate a scenario; print metrics, write metrics.json and plots")
    run.add_argument("scenario", nargs="?", help=scenario_help)
    run.add_argument("--controller", choices=CONTROLLERS, help="override the scenario's controller")
    run.add_argument("--out", help="output folder (default: out/<scenario>_<controller>)")
    run.add_argument("--gif", action="store_true", help="also write an animated GIF")
    run.add_argument("--seed", type=int, help="run the seeded random scenario of the benchmarks instead "
                     "(default 0 when --agents or --walkers is given)")
    run.add_argument("--agents", type=int, help="agents of the seeded scenario (default 3)")
    run.add_argument("--walkers", action="store_true",
                     help="with --seed: the seeded scenario of the walkers benchmark (2-4 robots and a walker)")
    run.add_argument("--mcap", help="also write an MCAP log of the simulation to this file "
                     "(a run on hardware always writes DIR/<plant.log>)")
    run.add_argument("--hardware", action="store_true",
                     help="drive the real robots of the scenario's plant section (plant.host:plant.port); "
                          "without it (or --plant) a scenario with a plant section is simulated")
    run.add_argument("--plant", metavar="HOST:PORT",
                     help="drive the robots over this rosbridge server (implies --hardware; overrides "
                          "plant.host and plant.port), e.g. a local `homogame rig`")
    run.add_argument("--meshcat", action="store_true",
                     help="watch the run live in Meshcat (a local server on 127.0.0.1; prints its URL); "
                          "the simulation then runs in real time (--realtime-rate)")
    run.add_argument("--realtime-rate", type=float, metavar="R",
                     help="pace the simulation at R x real time (default 1 with --meshcat, else 0: "
                          "as fast as possible)")
    run.add_argument("--html", metavar="FILE",
                     help="also write the run's Meshcat replay as one self-contained HTML page")
    run.add_argument("--sim", action="store_true",
                     help="simulate a scenario with a plant section without the notice (the default)")
    run.add_argument("--set", action="append", metavar="SECTION.FIELD=VALUE",
                     help="override a scenario field, e.g. game.rti_iterations=2 (repeatable)")
    run.add_argument("--preset", help=PRESET_HELP)
    run.set_defaults(func=cmd_run)

    plot = sub.add_parser("plot", help="redraw a saved run's trajectory figure from its files")
    plot.add_argument("run_dir", metavar="RUN_DIR", help="a folder written by homogame run")
    plot.add_argument("--out", help="the figure (default: RUN_DIR/trajectories.png)")
    plot.add_argument("--gif", action="store_true", help="also the animated GIF, beside the figure")
    plot.set_defaults(func=cmd_plot)

    rep = sub.add_parser("replay", help="a saved run in Meshcat: a self-contained HTML replay page")
    rep.add_argument("run_dir", metavar="RUN_DIR", help="a folder written by homogame run")
    rep.add_argument("--html", metavar="FILE", help="the page (default: RUN_DIR/replay.html)")
    rep.add_argument("--meshcat", action="store_true",
                     help="also show it in a live Meshcat (prints its URL; on a terminal, Enter closes it)")
    rep.set_defaults(func=cmd_replay)

    rig = sub.add_parser("rig", help="serve an offline rosbridge lab that simulates the scenario's Jackals and VICON")
    rig.add_argument("scenario", help="a scenario with a plant section, e.g. jackal_lab")
    rig.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    rig.add_argument("--port", type=int, help="port (default: the plant's port; 0 = any free port)")
    rig.set_defaults(func=cmd_rig)

    cmp_ = sub.add_parser("compare", help="run several controllers on one scenario; side-by-side figure")
    cmp_.add_argument("scenario", nargs="?", help=scenario_help)
    cmp_.add_argument("--controllers", nargs="+", choices=CONTROLLERS, default=["homotopy", "baseline"])
    cmp_.add_argument("--out", help="output folder (default: out/<scenario>_compare)")
    cmp_.add_argument("--set", action="append", metavar="SECTION.FIELD=VALUE",
                     help="override a scenario field, e.g. game.rti_iterations=2 (repeatable)")
    cmp_.add_argument("--preset", help=PRESET_HELP)
    cmp_.set_defaults(func=cmd_compare)

    dia = sub.add_parser("diagram", help="the scenario's Drake diagram: Graphviz text, or drawn (.png/.svg/.pdf, needs dot)")
    dia.add_argument("scenario", nargs="?", help=scenario_help)
    dia.add_argument("--controller", choices=CONTROLLERS, help="override the scenario's controller")
    dia.add_argument("--out", help="output file: .png, .svg or .pdf drawn by Graphviz's dot, any other "
                     "name the text (default: print the text)")
    dia.set_defaults(func=cmd_diagram)

    hom = sub.add_parser("homotopy", help="plan homotopy classes (at the starts, or --progress along); draw them, write paths.json")
    hom.add_argument("scenario", nargs="?", help=scenario_help)
    hom.add_argument("--out", help="output folder (default: out/<scenario>_classes)")
    hom.add_argument("--index", type=int, help="resample index s of the ranking figure (default P/2)")
    hom.add_argument("--progress", type=float,
                     help="plan with every agent this fraction along its straight line (default: the "
                          "first moment, from the starts on, at which the most agents have several classes)")
    hom.add_argument("--set", action="append", metavar="SECTION.FIELD=VALUE",
                     help="override a scenario field, e.g. planner.others=snapshot (repeatable)")
    hom.add_argument("--preset", help=PRESET_HELP)
    hom.set_defaults(func=cmd_homotopy)

    bm = sub.add_parser("benchmark", help="the paper's experiments: table1, irrational, prefilter-rank, "
                        "timing, stress; walkers (who never yield); ablations (ours against the paper's); "
                        "congestion (Table I at several N)")
    bm.add_argument("which", choices=["table1", "irrational", "prefilter-rank", "timing", "stress", "walkers",
                                      "ablations", "congestion"])
    bm.add_argument("--trials", type=int, nargs="+", default=[100],
                    help="runs (seeds) per agent count; congestion: one count for every N, e.g. 100 50 50 50")
    bm.add_argument("--agents", type=int, nargs="+", default=None,
                    help="agent counts (table1 uses the first; default 3, or 3 4 5 6 for timing)")
    bm.add_argument("--controllers", nargs="+", choices=CONTROLLERS, default=list(CONTROLLERS),
                    help="the controllers to run (congestion, walkers: the variants they run, e.g. homotopy "
                         "keeps ours and the paper's)")
    bm.add_argument("--out", help="output folder (default: out/benchmark_<which>)")
    bm.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                    help="local worker processes (default: all cores)")
    bm.add_argument("--scheduler", help="run on a Dask cluster instead, e.g. tcp://HOST:8786")
    bm.add_argument("--resume", action="store_true", help="keep finished runs of an interrupted sweep")
    bm.add_argument("--time-limit", type=float, help="override every run's simulated time limit [s]")
    bm.add_argument("--first-seed", type=int, default=0,
                    help="table1, stress, walkers, ablations: seeds FIRST_SEED .. FIRST_SEED + trials - 1 (default 0)")
    bm.add_argument("--solver", choices=["snopt", "ipopt", "sqp-rti"],
                    help="table1, stress, irrational, walkers, ablations, congestion: the games' solver "
                         "(default: the scenario's, SQP-RTI)")
    bm.add_argument("--solvers", nargs="+", choices=["snopt", "ipopt", "sqp-rti"], default=["snopt", "sqp-rti"],
                    help="timing: the game solver modes to compare (default snopt sqp-rti)")
    bm.add_argument("--set", action="append", metavar="SECTION.FIELD=VALUE",
                     help="override a scenario field, e.g. game.rti_iterations=2 (repeatable)")
    bm.add_argument("--preset", help=PRESET_HELP)
    bm.set_defaults(func=cmd_benchmark)

    pr = sub.add_parser("paired", help="compare two benchmark sweeps on the seeds both ran (e.g. SNOPT vs SQP-RTI)")
    pr.add_argument("a", help="folder of the reference sweep (its results.jsonl)")
    pr.add_argument("b", help="folder of the sweep compared against it")
    pr.add_argument("--controller", default="homotopy",
                    help="the controller compared (in A; default homotopy), or in a sweep of "
                         "variants (congestion, walkers, ablations) a variant's label, e.g. paper")
    pr.add_argument("--against", metavar="CONTROLLER_B",
                    help="B's controller or variant, if not the same: e.g. paired DIR DIR "
                         "--controller baseline --against homotopy compares two of one sweep")
    pr.set_defaults(func=cmd_paired)

    bp = sub.add_parser("bench-planner", help="time the homotopy planner and prefilter on seeded random scenarios")
    bp.add_argument("--agents", type=int, nargs="+", default=[3, 4, 5, 6])
    bp.add_argument("--trials", type=int, default=100)
    bp.add_argument("--json", help="also write the results as JSON")
    bp.set_defaults(func=cmd_bench_planner)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "command", None) == "benchmark" and args.agents is None:
        args.agents = {"timing": [3, 4, 5, 6, 8], "prefilter-rank": [3, 4, 5], "stress": [3, 4, 5],
                       "congestion": [3, 4, 5, 6]}.get(args.which, [3])
    try:
        return args.func(args)
    except ScenarioError as exc:
        print(f"homogame: error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        from .hardware.fleet import FleetError
        if not isinstance(exc, FleetError):
            raise
        print(f"homogame: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("homogame: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. homogame diagram | head: the reader has what it wanted
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # no second error when Python flushes stdout
        return 141


if __name__ == "__main__":
    sys.exit(main())
