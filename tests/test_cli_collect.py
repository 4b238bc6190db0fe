import json
import os
import subprocess
import sys
from pathlib import Path

import yaml

from conftest import SCENARIOS


def bench_critic(*args, cwd):
    exe = Path(sys.executable).with_name("bench-critic")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "bench_critic.cli"]
    path = [str(Path(__file__).resolve().parents[1]), *filter(None, [os.environ.get("PYTHONPATH")])]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(path)}
    return subprocess.run([*cmd, *args], cwd=cwd, capture_output=True, text=True, env=env, timeout=600)


def test_collect_end_to_end_writes_data_report_and_picture(tmp_path):
    # a tiny scenario that extends the shipped hand part, driven through the real CLI
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "hand.yaml").write_text((SCENARIOS / "parts" / "hand.yaml").read_text())
    shipped = yaml.safe_load((SCENARIOS / "horseshoe.yaml").read_text())
    shipped["profiles"]["quick"]["data"].update(episodes=3, max_steps=50)
    scenario = tmp_path / "tiny.yaml"
    scenario.write_text(yaml.safe_dump(shipped))
    res = bench_critic("collect", str(scenario), "--profile", "quick", "--workers", "2", "--no-progress",
                       "--cache-dir", "cache", "--out", "report", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    summary = json.loads((tmp_path / "report" / "summary.json").read_text())
    assert summary["episodes"] == 3 and 0 < summary["transitions"] <= 150
    png = (tmp_path / "report" / "workspace.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    md = (tmp_path / "report" / "summary.md").read_text()
    assert "| transitions |" in md and "| workspace width x height" in md
    instrument = summary["instrument"]
    assert instrument["hand"] == {"model": "padded", "version": 2}
    assert 0 <= instrument["smoothness"]["large_step_share"] <= 1 and instrument["workspace"]["width_mm"] > 0
    assert "skipped" in instrument["learnability"]  # 3 episodes: nothing to train a model on and hold out
    [meta_path] = (tmp_path / "cache").rglob("dataset-3.json")
    meta = json.loads(meta_path.read_text())
    assert meta["provenance"]["packages"]["pybullet"] == "3.2.7" and meta["seed"] == shipped["seed"]
    # the second run takes everything from the cache
    again = bench_critic("collect", str(scenario), "--profile", "quick", "--no-progress",
                         "--cache-dir", "cache", "--out", "report2", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    second = json.loads((tmp_path / "report2" / "summary.json").read_text())
    assert "collection_transitions_per_s" not in second  # nothing was simulated
    for key in ("transitions", "episode_length", "episode_end", "x_mm_p1_p50_p99", "key"):
        assert second[key] == summary[key]


def test_collect_refuses_a_bad_scenario_without_a_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\ndata: {episodes: 0}\n")
    res = bench_critic("collect", str(bad), "--cache-dir", "cache", cwd=tmp_path)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert f"{bad}" in res.stderr and "data.episodes" in res.stderr
    assert not (tmp_path / "cache").exists()
