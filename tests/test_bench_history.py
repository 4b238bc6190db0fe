"""``tox -e bench`` keeps a history: each run is saved as machine-tagged JSON and compared with the last one, and
``bench_critic.bench_table`` turns a saved run into the README's table."""

from __future__ import annotations

import configparser
import subprocess
import sys

from bench_critic import bench_table

from conftest import ROOT

BENCH = '''
def test_sum_speed(benchmark):
    benchmark.extra_info.update(items_per_s=12345)
    assert benchmark(sum, range(1000)) == 499500
'''


def bench_flags() -> list[str]:
    tox = configparser.ConfigParser(interpolation=None)
    tox.read(ROOT / "tox.ini")
    command = " ".join(tox["testenv:bench"]["commands"].replace("\\\n", " ").split())
    return [f for f in command.split() if f.startswith("--benchmark-")]


def test_the_bench_env_saves_into_results_and_compares():
    flags = bench_flags()
    assert "--benchmark-storage=file://{tox_root}/results/bench" in flags
    assert "--benchmark-autosave" in flags and "--benchmark-compare" in flags


def test_two_saved_runs_compare_and_tabulate(tmp_path):
    (tmp_path / "test_speed.py").write_text(BENCH)
    flags = [f.replace("{tox_root}/results/bench", str(tmp_path / "store")) for f in bench_flags()
             if f != "--benchmark-only"]
    for _run in (1, 2):  # the first has nothing to compare with, the second compares with the first
        res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--rootdir",
                              str(tmp_path), str(tmp_path / "test_speed.py"), *flags],
                             capture_output=True, text=True, cwd=tmp_path)
        assert res.returncode == 0, res.stdout + res.stderr
    saved = sorted((tmp_path / "store").glob("*/*.json"))
    assert [p.name[:4] for p in saved] == ["0001", "0002"]
    assert saved[0].parent.name.startswith(("Linux", "Darwin", "Windows"))  # tagged by machine
    assert bench_table.newest(tmp_path / "store") == saved[1]
    text = bench_table.table(saved[1])
    assert "| test_sum_speed |" in text and "items_per_s 12345" in text
    assert bench_table.main([str(tmp_path / "missing.json")]) == 1
