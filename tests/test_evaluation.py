"""The evaluation suite: tables, CSV and plots; resume; worker-count independence; Dask."""

import json
import sys

import pytest

from drake_homogame import evaluation
from drake_homogame.cli import main

FAST = ["baseline", "nh-orca"]


def _comparable(result):
    """A result without its wall-clock timings."""
    m = dict(result["metrics"])
    m.pop("wall_time")
    m.pop("step_time_ms")
    return result["key"], json.dumps(m, sort_keys=True)


def test_table1_with_two_workers_writes_table_csv_and_plots(tmp_path, capsys):
    assert main(["benchmark", "table1", "--trials", "3", "--workers", "2", "--controllers", *FAST,
                 "--time-limit", "25", "--out", str(tmp_path)]) == 0
    md = (tmp_path / "table1.md").read_text()
    assert "| baseline |" in md and "| nh-orca |" in md and "(+0.0%)" in md
    data = json.loads((tmp_path / "table1.json").read_text())
    assert data["complete"] and data["summary"]["baseline"]["runs"] == 3
    wins = sum(data["summary"][c]["wins_fastest_time"] for c in FAST)
    assert wins == pytest.approx(sum(data["summary"][c]["success"] for c in FAST) / 2 * 3, abs=3)
    rows = (tmp_path / "runs.csv").read_text().splitlines()
    assert rows[0].startswith("seed,agents,controller,status,agent")
    assert len(rows) == 1 + 3 * 2 * 3  # scenarios x controllers x agents
    for png in ("table1_boxplots.png", "table1_trajectories.png"):
        assert (tmp_path / png).read_bytes()[:4] == b"\x89PNG"
    assert "Table I" in capsys.readouterr().out


def test_resume_redoes_only_the_missing_runs(tmp_path):
    jobs = evaluation.table1_jobs(2, 3, ["nh-orca"])
    path = tmp_path / "results.jsonl"
    first = evaluation.execute(jobs, path, progress=False)
    lines = path.read_text().splitlines()
    # Interrupted after the first result, in the middle of writing the second.
    path.write_text(lines[0] + "\n" + lines[1][:40])
    resumed = evaluation.execute(jobs, path, resume=True, progress=False)
    kept = json.loads(lines[0])
    assert resumed[0]["metrics"]["wall_time"] == kept["metrics"]["wall_time"]  # not rerun
    assert [_comparable(r) for r in resumed] == [_comparable(r) for r in first]
    assert len(evaluation.load_results(path)) == 2


def test_stress_runs_its_seeds_from_first_seed():
    jobs = evaluation.stress_jobs(2, [8, 10], first_seed=50)
    assert [(j["agents"], j["seed"]) for j in jobs] == [(8, 50), (8, 51), (10, 50), (10, 51)]


def test_results_do_not_depend_on_the_number_of_workers(tmp_path):
    jobs = evaluation.table1_jobs(2, 3, FAST, time_limit=6.0)
    one = evaluation.execute(jobs, tmp_path / "one.jsonl", workers=1, progress=False)
    two = evaluation.execute(jobs, tmp_path / "two.jsonl", workers=2, progress=False)
    assert [_comparable(r) for r in one] == [_comparable(r) for r in two]


def test_runs_on_a_dask_local_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    jobs = evaluation.table1_jobs(2, 3, ["nh-orca"])
    local = evaluation.execute(jobs, tmp_path / "local.jsonl", progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        remote = evaluation.execute(jobs, tmp_path / "dask.jsonl", scheduler=cluster.scheduler_address,
                                    progress=False)
    assert [_comparable(r) for r in remote] == [_comparable(r) for r in local]


def test_a_crashing_run_is_recorded_and_the_sweep_goes_on(tmp_path):
    jobs = [{"kind": "run", "controller": "nh-orca", "agents": 1, "seed": 0},   # invalid: 1 agent
            {"kind": "run", "controller": "nh-orca", "agents": 2, "seed": 0}]
    results = evaluation.execute(jobs, tmp_path / "r.jsonl", progress=False)
    assert results[0]["status"] == "crash" and "need at least 2 agents" in results[0]["error"]
    assert "Traceback" in results[0]["traceback"]
    assert results[1]["status"] == "ok"


def test_irrational_benchmark_writes_figure_and_table(tmp_path):
    assert main(["benchmark", "irrational", "--controllers", "nh-orca", "--workers", "1",
                 "--out", str(tmp_path)]) == 0
    md = (tmp_path / "irrational.md").read_text()
    assert "| nh-orca |" in md
    assert (tmp_path / "irrational.png").read_bytes()[:4] == b"\x89PNG"


def test_timing_reports_both_solver_modes(tmp_path):
    assert main(["benchmark", "timing", "--trials", "1", "--agents", "3", "--workers", "1",
                 "--time-limit", "0.5", "--out", str(tmp_path)]) == 0
    md = (tmp_path / "timing.md").read_text()
    assert "game, K candidates [snopt]" in md and "game, K candidates [sqp-rti]" in md
    table = json.loads((tmp_path / "timing.json").read_text())
    assert table["snopt/3"]["game_ms"]["ticks"] == table["sqp-rti/3"]["game_ms"]["ticks"] == 5


def test_paired_comparison_uses_only_runs_both_sweeps_finished(tmp_path):
    import json

    from drake_homogame.evaluation import paired_comparison

    def sweep(name, times, success):
        d = tmp_path / name
        d.mkdir()
        with open(d / "results.jsonl", "w") as f:
            for seed, (t, ok) in enumerate(zip(times, success)):
                agents = [{"name": "R1", "scripted": False, "reached": ok, "completion_time": t,
                           "path_length": 2 * t}]
                f.write(json.dumps({"key": f"k{seed}", "status": "ok",
                                    "job": {"controller": "homotopy", "agents": 3, "seed": seed},
                                    "metrics": {"success": ok, "collisions": 0, "agents": agents}}) + "\n")
        return d

    a = sweep("a", [10.0, 12.0, 14.0], [True, True, True])
    b = sweep("b", [11.0, 99.0, 15.4], [True, False, True])   # seed 1 timed out in B
    md = paired_comparison(a, b)
    assert "3 common runs, 2 finished by both" in md
    assert "| completion_time [s] | 12.000 | 13.200 | +10.0 % | +1.200 |" in md


def test_paired_comparison_tells_variants_of_one_controller_apart(tmp_path):
    import json

    from drake_homogame.evaluation import paired_comparison

    with open(tmp_path / "results.jsonl", "w") as f:
        for variant, t in (("homotopy", 10.0), ("paper", 13.0), ("baseline", 11.0)):
            agents = [{"name": "R1", "scripted": False, "reached": True, "completion_time": t,
                       "path_length": 5.0}]
            job = {"controller": "baseline" if variant == "baseline" else "homotopy",
                   "variant": variant, "agents": 3, "seed": 0}
            f.write(json.dumps({"key": variant, "status": "ok", "job": job,
                                "metrics": {"success": True, "collisions": 0, "agents": agents}}) + "\n")
    md = paired_comparison(tmp_path, tmp_path, "baseline", "paper")
    assert "| completion_time [s] | 11.000 | 13.000 | +18.2 % | +2.000 |" in md
    assert "| completion_time [s] | 11.000 | 10.000 |" in paired_comparison(tmp_path, tmp_path, "baseline", "homotopy")


def test_congestion_writes_table1_per_n_paired_with_the_baseline_and_the_curve(tmp_path):
    assert main(["benchmark", "congestion", "--agents", "3", "4", "--trials", "2", "1", "--workers", "2",
                 "--time-limit", "2", "--out", str(tmp_path)]) == 0
    md = (tmp_path / "congestion.md").read_text()
    assert "N = 3: 2 seeded crossings" in md and "N = 4: 1 seeded crossings" in md
    for label in ("| homotopy |", "| baseline |", "| nh-orca |", "| paper |"):
        assert md.count(label) == 2
    data = json.loads((tmp_path / "congestion.json").read_text())
    assert [r["runs"] for r in data["rows"]["3"]] == [2, 2, 2, 2]
    assert (tmp_path / "congestion.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["benchmark", "congestion", "--agents", "3", "4", "--trials", "1", "2", "3",
                 "--out", str(tmp_path)]) == 2   # a count for each N, or one for all


def test_congestion_runs_only_the_variants_of_the_controllers_asked_for(tmp_path):
    assert main(["benchmark", "congestion", "--agents", "3", "--trials", "1", "--workers", "1",
                 "--time-limit", "1", "--controllers", "baseline", "nh-orca", "--out", str(tmp_path)]) == 0
    jobs = [json.loads(line)["job"] for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert sorted(j["variant"] for j in jobs) == ["baseline", "nh-orca"]


def test_ablations_pair_every_variant_with_the_baseline(tmp_path):
    from drake_homogame.evaluation import ABLATION_VARIANTS

    assert main(["benchmark", "ablations", "--trials", "1", "--workers", "2", "--time-limit", "1.5",
                 "--out", str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "ablations.json").read_text())["rows"]
    assert [r["label"] for r in rows] == [v[0] for v in ABLATION_VARIANTS]
    assert all(r["runs"] == 1 for r in rows)
    assert "| paper + predicted planner |" in (tmp_path / "ablations.md").read_text()


def test_bench_planner_times_what_the_planner_system_runs(tmp_path):
    import json

    from drake_homogame.cli import main

    out = tmp_path / "planner.json"
    assert main(["bench-planner", "--agents", "3", "--trials", "2", "--json", str(out)]) == 0
    row = json.loads(out.read_text())["rows"][0]
    assert row["agents"] == 3 and row["num_valid"]["mean"] >= 1
    assert 0 < row["planner_ms"]["mean"] <= row["total_ms"]["max"]


SWEEP_KILLED = """
import os, sys, time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from drake_homogame.evaluation import _sweep_worker
if __name__ == "__main__":
    pool = ProcessPoolExecutor(2, mp_context=get_context("spawn"), initializer=_sweep_worker,
                               initargs=(os.getpid(),))
    futures = [pool.submit(time.sleep, 120) for _ in range(2)]
    time.sleep(0.5)
    while len(pool._processes) < 2:
        time.sleep(0.1)
    print(" ".join(str(p) for p in pool._processes), flush=True)
    time.sleep(120)
"""


def test_a_killed_sweep_leaves_no_worker_running(tmp_path):
    """Its workers end with it instead of running their jobs on (and skewing the next timing)."""
    import os
    import signal
    import subprocess
    import time

    script = tmp_path / "sweep.py"
    script.write_text(SWEEP_KILLED)
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    workers = []
    try:
        workers = [int(p) for p in parent.stdout.readline().split()]
        assert len(workers) == 2
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        deadline = time.monotonic() + 20
        alive = workers
        while alive and time.monotonic() < deadline:
            time.sleep(0.2)
            alive = [w for w in workers if _running(w)]
        assert alive == []
    finally:
        parent.kill()
        for w in workers:  # (if the test failed)
            try:
                os.kill(w, signal.SIGKILL)
            except ProcessLookupError:
                pass


def _running(pid: int) -> bool:
    import os
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False
