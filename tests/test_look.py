"""Looking at a run (issue 18): Meshcat, the replay page in a real browser, Foxglove's channels
in the MCAP log, figures redrawn from a run's files, collisions marked."""

import base64
import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from drake_homogame.cli import main

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _recording(html: str) -> dict:
    """path -> {track name: number of keyframes} of the page's Meshcat animation."""
    msgpack = pytest.importorskip("msgpack")
    for payload in re.findall(r'fetch\("data:application/octet-binary;base64,([^"]+)"\)', html):
        command = msgpack.unpackb(base64.b64decode(payload))
        if command.get("type") == "set_animation":
            return {a["path"]: {t["name"]: len(t["keys"]) for t in a["clip"]["tracks"]}
                    for a in command["animations"]}
    return {}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """``homogame run`` of 2 s of the default crossing, with the MCAP log and the replay page."""
    out = tmp_path_factory.mktemp("look") / "run"
    assert main(["run", "--set", "simulation.time_limit=2", "--out", str(out), "--mcap",
                 str(out / "run.mcap"), "--html", str(out / "replay.html")]) == 0
    return out


def test_meshcat_visualizer_draws_a_3_robot_run_and_records_every_tick(crossing):
    from drake_homogame.diagram import build_diagram, close_workers, simulate
    from drake_homogame.meshcat_view import RunScene

    crossing.simulation.time_limit = 1.0
    scene = RunScene(crossing)
    handles = build_diagram(crossing, scene=scene)
    try:
        simulate(crossing, handles)
    finally:
        close_workers(handles)
    m = scene.meshcat
    assert m.web_url().startswith("http://127.0.0.1:")
    for name in ("R1", "R2", "R3"):
        for path in (f"agents/{name}/disc", f"agents/{name}/heading", f"names/{name}", f"goals/{name}/pad",
                     f"plans/t00005/{name}/horizon", f"plans/t00005/{name}/candidates"):
            assert m.HasPath(f"/homogame/{path}"), path
    assert any(m.HasPath(f"/homogame/plans/t{k:05d}/R1/selected") for k in range(10))
    recording = _recording(scene.html())
    assert recording["/homogame/agents/R1"][".position"] >= 10   # a frame per tick
    assert recording["/homogame/plans/t00005"][".visible"] == 3    # hidden, shown at its tick, hidden


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (apt-get install chromium; .ci/run does)")
def test_the_replay_page_shows_the_robots_in_headless_chromium(run_dir, tmp_path):
    import matplotlib.image as mpimg

    from drake_homogame.view import TAB10, rgb

    page = run_dir / "replay.html"
    assert "<script" in page.read_text() and not re.search(r'<script[^>]+src="http', page.read_text())
    shot = tmp_path / "page.png"
    offline = ["--disable-background-networking", "--disable-component-update", "--no-first-run",
               "--disable-sync", "--disable-domain-reliability", "--host-resolver-rules=MAP * ~NOTFOUND",
               f"--user-data-dir={tmp_path / 'profile'}"]  # no lookups beyond this machine
    command = [CHROMIUM, "--headless", "--no-sandbox", *offline, "--window-size=800,600",
               "--timeout=5000", f"--screenshot={shot}", page.as_uri()]
    # --timeout: the shot is taken 5 s after the load starts (the page has drawn by then). The
    # virtual-time budget used before hung 1 run in 5 on Chromium 150 (both of CI's attempts, once).
    ok, stderr = False, ""
    for _ in range(2):  # should Chromium hang all the same: kill, try again
        try:
            done = subprocess.run(command, capture_output=True, text=True, timeout=60)
            ok, stderr = done.returncode == 0 and shot.exists(), done.stderr
        except subprocess.TimeoutExpired as hung:
            ok, stderr = shot.exists(), hung.stderr or b""  # written before the hang
            stderr = stderr.decode(errors="replace") if isinstance(stderr, bytes) else stderr  # bytes, even with text=True
        if ok:
            break
    assert ok, stderr[-2000:]
    image = mpimg.imread(shot)[..., :3]
    assert image.std() > 0.05  # not blank
    for color in TAB10[:3]:    # R1, R2, R3
        assert np.sum(np.linalg.norm(image - rgb(color), axis=-1) < 0.2) > 200, color
    assert np.sum(np.linalg.norm(image - rgb(TAB10[4]), axis=-1) < 0.2) < 50  # a colour no robot has


def test_the_mcap_log_has_foxglove_channels_that_decode(run_dir):
    from mcap.reader import make_reader

    from drake_homogame.mcap_log import read_mcap

    with open(run_dir / "run.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    schema_of = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    assert schema_of["/R1/pose"].name == "homogame.Pose2D"   # today's channels stay
    for topic, name in (("/tf", "foxglove.FrameTransform"), ("/scene", "foxglove.SceneUpdate"),
                        ("/plans", "foxglove.SceneUpdate"), ("/R1/world_pose", "foxglove.PoseInFrame")):
        assert schema_of[topic].name == name and schema_of[topic].encoding == "protobuf", topic
    log = read_mcap(run_dir / "run.mcap", foxglove=True)
    assert len(log["/scene"]) == len(log["/R1/pose"]) >= 20
    assert {t["childFrameId"] for t in log["/tf"]} == {"R1", "R2", "R3"}
    entities = {e["id"]: e for e in log["/scene"][10]["entities"]}
    assert {"agent/R1", "goal/R1", "agent/R3"} <= set(entities)
    assert entities["agent/R1"]["texts"][0]["text"] == "R1" and entities["agent/R1"]["cylinders"]
    plan = {e["id"]: e for e in log["/plans"][10]["entities"]}["plan/R1"]
    assert len(plan["lines"]) >= 2 and len(plan["lines"][-1]["points"]) >= 2
    x = log["/R1/world_pose"][10]["pose"]["position"]["x"]
    assert x == pytest.approx(log["/R1/pose"][10]["x"])


def test_plot_redraws_a_run_from_its_files(run_dir, tmp_path, capsys):
    import matplotlib.image as mpimg

    from drake_homogame.run_files import load_run

    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    (copy / "trajectories.png").unlink()
    assert main(["plot", str(copy)]) == 0
    # the same figure, but for anti-aliasing (the CSV keeps 10 µm)
    np.testing.assert_allclose(mpimg.imread(copy / "trajectories.png"), mpimg.imread(run_dir / "trajectories.png"),
                               atol=2 / 255)
    result = load_run(copy)
    assert result.name == "three_robot_crossing" and result.controller == "homotopy"
    assert result.states.shape == (len(result.times), 3, 3)
    capsys.readouterr()
    (copy / "scenario.yaml").unlink()
    assert main(["plot", str(copy)]) == 2
    err = capsys.readouterr().err
    assert err.strip() == f"homogame: error: RUN_DIR: {str(copy)!r} has no scenario.yaml (a folder written by homogame run)"


def test_collisions_and_the_closest_approach_are_marked(tmp_path):
    """Two walkers walk into each other (scripted agents ignore everyone)."""
    import matplotlib.pyplot as plt

    from drake_homogame.plotting import draw_trajectories
    from drake_homogame.run_files import load_run

    scenario = tmp_path / "walkers.yaml"
    scenario.write_text("""agents:
  - {name: R1, start: [-2.0, -4.0, 0.0], goal: [4.0, -4.0]}
  - {name: W1, start: [-2.0, 0.0, 0.0], goal: [2.0, 0.0], scripted: {waypoints: [[2.0, 0.0]], speed: 0.5}}
  - {name: W2, start: [2.0, 0.0, 3.1416], goal: [-2.0, 0.0], scripted: {waypoints: [[-2.0, 0.0]], speed: 0.5}}
simulation: {time_limit: 5.0}
""")
    out = tmp_path / "run"
    assert main(["run", str(scenario), "--controller", "nh-orca", "--out", str(out)]) == 0
    assert json.loads((out / "metrics.json").read_text())["collisions"] == 1
    fig, ax = plt.subplots()
    draw_trajectories(ax, load_run(out))
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(label.startswith("collision: W1–W2") for label in labels), labels
    assert any(label.startswith("closest: W1–W2") for label in labels)
    assert {"start", "goal"} <= set(labels)
    assert ax.get_title() == "walkers, nh-orca: trajectories"
    plt.close(fig)


def test_homotopy_picks_a_moment_with_several_classes_by_default(tmp_path, capsys):
    assert main(["homotopy", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "planning at the starts, where 3 of 3 agents have several classes" in err
    assert (tmp_path / "ranking.png").exists()
