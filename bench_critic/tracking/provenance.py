"""What a run records about where it ran: package versions, git commit, host and CPU."""

from __future__ import annotations

import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

PACKAGES = ("bench-critic", "pybullet", "numpy", "torch", "gpytorch", "pandas", "pyarrow", "pydantic",
            "rerun-sdk", "matplotlib", "ray")


def package_versions() -> dict[str, str | None]:
    """Installed versions of the packages results depend on (None where not installed)."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_state(root: str | Path | None = None) -> dict[str, object]:
    """The commit of the source tree and whether it had uncommitted changes (None outside git)."""
    root = Path(root) if root else Path(__file__).resolve().parents[2]

    def git(*args: str) -> str | None:
        try:
            res = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return res.stdout.strip() if res.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    dirty = None if commit is None else bool(git("status", "--porcelain", "--untracked-files=no"))
    return {"commit": commit, "dirty": dirty}


def host_info() -> dict[str, object]:
    """Host name, OS, processor and core count."""
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os

    return {"host": platform.node(), "os": platform.platform(), "cpu": cpu, "cores": os.cpu_count(),
            "argv": sys.argv}


def provenance() -> dict[str, object]:
    """Everything above in one mapping, for metadata and manifests."""
    return {"packages": package_versions(), "git": git_state(), "host": host_info()}
