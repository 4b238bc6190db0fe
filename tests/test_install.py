"""The install path a new user takes: one test command shared by the README and CI, no system-wide pip, a Python
range pybullet has wheels for."""

from __future__ import annotations

import re
import tomllib

from conftest import ROOT


def readme_test_command() -> str:
    readme = (ROOT / "README.md").read_text()
    section = readme.split("this is the command `.ci/run` calls", 1)[1]
    return re.search(r"```bash\n(.+?)\n```", section, re.S).group(1).strip()


def test_ci_runs_exactly_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    command = readme_test_command()
    assert command in ci.splitlines()
    assert "tox -e lint,test" in command


def test_nothing_is_pip_installed_into_the_system_python():
    for text in [(ROOT / ".ci" / "run").read_text(), readme_test_command()]:
        for line in text.splitlines():
            if "pip install" in line:
                assert re.search(r"\.venv/bin/python -m pip install", line), line
                assert "python3 -m venv .venv" in line, line


def test_python_range_matches_the_pybullet_wheels():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert meta["requires-python"] == ">=3.11,<3.12"
    assert "pybullet==3.2.7" in meta["dependencies"] and "torch==2.13.0" in meta["dependencies"]
