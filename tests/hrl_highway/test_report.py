"""Noise sensitivity, figures and the reproduction report on the smoke run (tiny budgets, content asserted)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from hrl_highway import figures
from hrl_highway.cli import main
from hrl_highway.evaluation import summarize_tasks
from hrl_highway.noise import NOISE_COLUMNS
from hrl_highway.report import build_report, headline
from hrl_highway.stats import mean_ci95

NETWORKS = ("lane_keeping_left", "lane_keeping_right", "lane_change_left", "lane_change_right", "master")


@pytest.fixture(scope="module")
def report(smoke_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    (out / "discussion.md").write_text("The smoke run learns nothing; these numbers test the plumbing.\n")
    path = build_report(smoke_run, out, curves_dir=out / "no-curves", tasks=2, maneuver_episodes=1,
                        noise_episodes=2, workers=2)
    return path


def test_mean_ci95_against_hand_computed_values():
    mean, half = mean_ci95([1.0, 2.0, 3.0])
    assert mean == 2.0 and half == pytest.approx(4.302653 * 1.0 / np.sqrt(3))
    assert mean_ci95([5.0]) == (5.0, 0.0)
    values = np.arange(100.0)
    assert mean_ci95(values)[1] == pytest.approx(1.984217 * values.std(ddof=1) / 10, rel=1e-5)  # t(0.975, 99)


def test_noise_csv_has_every_network_and_scale_normalised_to_m0(report):
    with open(report.parent / "data" / "noise.csv", newline="") as file:
        reader = csv.DictReader(file)
        rows = list(reader)
    assert tuple(reader.fieldnames) == NOISE_COLUMNS
    assert sorted({r["network"] for r in rows}) == sorted(NETWORKS)
    for network in NETWORKS:
        mine = [r for r in rows if r["network"] == network]
        assert [float(r["noise_scale"]) for r in mine] == [float(m) for m in range(11)]
        assert all(r["episodes"] == "2" for r in mine)
        reference = float(mine[0]["mean_return"])
        assert float(mine[0]["normalized_reward"]) == pytest.approx(1.0)
        for r in mine:
            assert float(r["normalized_reward"]) == pytest.approx(float(r["mean_return"]) / reference)


def test_report_has_the_claims_tables_and_every_figure(report):
    text = report.read_text()
    for heading in ("## Claims", "## Driving tasks", "## Maneuvers on their own", "## Noise sensitivity",
                    "## Training curves (32 learners vs 1)", "## Discussion"):
        assert heading in text
    assert "about 25 % less driving time" in text and "`hrl-highway eval" in text
    assert "No training curves yet: `make curves`" in text
    assert "The smoke run learns nothing" in text
    images = [line.split("](")[1].rstrip(")") for line in text.splitlines() if line.startswith("![")]
    assert sorted(images) == sorted(["timeline_hrl_paper.png", "timeline_flat_paper.png", "timeline_hrl_random.png",
                                     "timeline_flat_random.png", "hrl_vs_flat_paper.png", "hrl_vs_flat_random.png",
                                     "noise.png"])
    for name in images:
        with Image.open(report.parent / name) as image:
            assert image.format == "PNG" and image.width > 500 and image.height > 300
    for network in NETWORKS:
        assert f"| {network} | 1.00 ± " in text  # the noise table, normalised to 1 at M = 0


def test_report_reuses_its_data_unless_refreshed(smoke_run, report):
    data = report.parent / "data"
    before = {p.name: p.stat().st_mtime_ns for p in data.iterdir()}
    build_report(smoke_run, report.parent, curves_dir=report.parent / "no-curves", tasks=2, maneuver_episodes=1,
                 noise_episodes=2)
    assert {p.name: p.stat().st_mtime_ns for p in data.iterdir()} == before


def test_timeline_figure_has_the_papers_panels(report):
    traces = figures.read_csv(report.parent / "data" / "traces.csv")
    figure = figures.plot_timeline(traces, report.parent / "t.png", "hrl", "paper")
    labels = [ax.get_ylabel() for ax in figure.axes]
    assert {"front-wheel angle [deg]", "speed [km/h]", "gap to car [m]", "speed of car [km/h]"} <= set(labels)
    steps = len(figures.select_trace(traces, "hrl", "paper"))
    assert len(figure.axes[1].lines[0].get_xdata()) == steps
    with pytest.raises(ValueError, match="no trace of flat task 3"):
        figures.select_trace(traces, "flat", "paper", task=3)


def test_hrl_vs_flat_box_plots_count_the_tasks(report):
    tasks = figures.read_csv(report.parent / "data" / "tasks.csv")
    masks = json.loads((report.parent / "data" / "evaluation.json").read_text())["settings"]["masks"]
    assert sorted(masks) == ["lanes", "safe"] and {r["mask"] for r in tasks} == {"lanes", "safe", "-"}
    tasks = [r for r in tasks if r["mask"] in (masks[0], "-")]  # as the report: the master's own mask
    traces = figures.read_csv(report.parent / "data" / "traces.csv")
    figure = figures.plot_hrl_vs_flat(tasks, traces, report.parent / "b.png", "random")
    labels = [t.get_text() for t in figure.axes[0].get_xticklabels()]
    assert labels == ["H-RL (n=2)", "flat (n=2)"]


def test_report_cli_refuses_an_unwritable_folder(smoke_run, tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("keep me\n")
    assert main(["report", "--run-dir", str(smoke_run), "--out", str(blocker / "report")]) == 2
    assert "is a file" in capsys.readouterr().err and blocker.read_text() == "keep me\n"


def test_report_tables_the_headline_figures_of_every_training_seed(smoke_run, tmp_path):
    import shutil

    import yaml

    other = tmp_path / "runs_seed1"
    shutil.copytree(smoke_run, other, ignore=shutil.ignore_patterns("tensorboard", "checkpoints", ".lock"))
    config = yaml.safe_load((other / "master" / "config.yaml").read_text())
    (other / "master" / "config.yaml").write_text(yaml.safe_dump({**config, "seed": 1}))
    out = tmp_path / "report"
    curves = Path(__file__).parent / "data" / "curves_before_pipeline"  # finished curve runs beside the seeds
    path = build_report(smoke_run, out, curves_dir=curves, tasks=2, maneuver_episodes=1,
                        noise_episodes=1, workers=1, seed_runs=(other,))
    text = path.read_text()
    assert "## Training seeds" in text and "No training curves yet" not in text and (out / "curves.png").is_file()
    header = next(line for line in text.splitlines() if line.startswith("| figure |"))
    assert "seed 0" in header and "seed 1 (`" in header and "runs_seed1" in header
    seed1 = json.loads((out / "data" / "runs_seed1" / "evaluation.json").read_text())
    hrl = next(s for s in seed1["tasks"] if s["policy"] == "hrl" and s["protocol"] == "paper")
    row = next(line for line in text.splitlines() if line.startswith("| H-RL paper: reached / collisions |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    expected = f"{100 * hrl['reached_rate']:.0f} % / {100 * hrl['collision_rate']:.0f} %"
    assert cells[2] == expected
    assert cells[1] == cells[2]  # the same networks on the same evaluation seeds
    assert any(line.startswith("| lane_change_left: success / courteous / over the limit / at most |") for line in text.splitlines())
    assert seed1["training_seed"] == 1
    shares = [r["high_speed_lane_share"] for r in figures.read_csv(out / "data" / "runs_seed1" / "tasks.csv")
              if r["policy"] == "hrl" and r["protocol"] == "paper" and r["mask"] == seed1["settings"]["masks"][0]]
    mean, half = mean_ci95(shares)
    fast_lane = f"{100 * mean:.1f} % ({100 * max(mean - half, 0):.1f}-{100 * min(mean + half, 1):.1f} %)"
    fast_row = next(line for line in text.splitlines() if line.startswith("| H-RL paper: fast lane (95 % interval) /"))
    assert [c.strip() for c in fast_row.strip("|").split("|")][2].startswith(fast_lane + " / ")
    shutil.rmtree(other)  # a run of another machine: the report keeps its column from the recorded evaluation
    # recorded before the summary had the share's interval: the report summarises its tasks.csv again
    recorded = json.loads((out / "data" / "runs_seed1" / "evaluation.json").read_text())
    for summary in recorded["tasks"]:
        del summary["high_speed_lane_share_ci95"]
    (out / "data" / "runs_seed1" / "evaluation.json").write_text(json.dumps(recorded))
    text = build_report(smoke_run, out, curves_dir=curves, tasks=2, maneuver_episodes=1, noise_episodes=1, workers=1,
                        seed_runs=(other,)).read_text()
    assert "seed 1 (`" in next(line for line in text.splitlines() if line.startswith("| figure |"))
    fast_row = next(line for line in text.splitlines() if line.startswith("| H-RL paper: fast lane (95 % interval) /"))
    assert [c.strip() for c in fast_row.strip("|").split("|")][2].startswith(fast_lane + " / ")
    assert next(line for line in text.splitlines() if line.startswith("| H-RL paper: reached / collisions |")) == row
    table = text[text.index("Final normalised reward per network"):text.index("## Figures")]
    # the curve runs are not here either: the report keeps the table and the figure it drew from them, and says so
    text = build_report(smoke_run, out, curves_dir=tmp_path / "no_curves", tasks=2, maneuver_episodes=1,
                        noise_episodes=1, workers=1).read_text()
    assert "No training curves yet" not in text and "those runs are not in" in text
    assert text[text.index("Final normalised reward per network"):text.index("## Figures")] == table
    assert "![training curves, 32 learners vs 1](curves.png)" in text


def test_headline_gives_the_fast_lane_share_with_its_interval():
    base = {"policy": "hrl", "mask": "safe", "protocol": "paper", "reached_destination": True, "collision": False,
            "driving_time_s": 10.0, "mean_speed_kmh": 80.0, "total_reward": 1.0, "lane_changes": 2,
            "lane_change_attempts": 2, "lane_change_timeouts": 0, "lane_change_failures": 0, "failure": ""}
    summary = summarize_tasks([{**base, "high_speed_lane_share": v, "overtook": v > 0.3} for v in (0.2, 0.3, 0.4, 0.5)])
    # s = sqrt(0.05 / 3), t(0.975, 3) = 3.182446
    assert summary[0]["high_speed_lane_share_ci95"] == pytest.approx(3.182446 * np.sqrt(0.05 / 3) / 2, rel=1e-6)
    key = "H-RL paper: fast lane (95 % interval) / as in the paper"
    assert headline({"settings": {"masks": ["safe"]}, "tasks": summary})[key] == "35.0 % (14.5-55.5 %) / 50 %"
    one = summarize_tasks([{**base, "high_speed_lane_share": 0.9, "overtook": True},
                           {**base, "high_speed_lane_share": 1.0, "overtook": True}])
    assert headline({"settings": {"masks": ["safe"]}, "tasks": one})[key].startswith("95.0 % (31.5-100.0 %)")  # clipped
    del summary[0]["high_speed_lane_share_ci95"]  # a summary recorded before the interval
    assert headline({"settings": {"masks": ["safe"]}, "tasks": summary})[key] == "35 % / 50 %"


def test_a_run_folders_seed_is_its_masters_or_else_that_of_a_stage_it_holds_or_else_its_evaluations(tmp_path):
    import yaml

    from hrl_highway.report import _run_seed

    assert _run_seed(tmp_path, {}) == "?"
    assert _run_seed(tmp_path, {"training_seed": 3}) == 3  # the folder is gone, its evaluation kept the seed
    (tmp_path / "flat").mkdir()
    (tmp_path / "flat" / "config.yaml").write_text(yaml.safe_dump({"seed": 1}))
    assert _run_seed(tmp_path, {"training_seed": 3}) == 1  # a folder of further seeds holding the flat baseline only
    (tmp_path / "master").mkdir()
    (tmp_path / "master" / "config.yaml").write_text(yaml.safe_dump({"seed": 2}))
    assert _run_seed(tmp_path, {}) == 2
