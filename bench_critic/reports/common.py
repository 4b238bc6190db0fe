"""What every report shares: its header (title, command, provenance, the instrument line), writing the
markdown, saving a figure (PNG and its PDF twin), formatting numbers and intervals for the tables."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bench_critic.tracking.atomic import atomic_write, atomic_write_text  # noqa: E402


def report_header(manifest: dict, title: str, run_dir: Path | None = None) -> list[str]:
    """Title, command, provenance and the instrument line of a run's report."""
    from bench_critic.evaluation.instrument import instrument_summary, read_instrument

    git = manifest.get("git", {})
    lines = [f"# {title}: {manifest['scenario']} ({manifest['profile']} profile)", "",
             f"Command: `{manifest['command']}`  ",
             f"Scenario hash `{manifest['hash']}`, seed {manifest['seed']}, commit `{git.get('commit')}`"
             f"{' (dirty)' if git.get('dirty') else ''}.", ""]
    adopted = manifest.get("adopted")
    if adopted and sum(adopted["cells"].values()):  # bench-critic run --reuse-cells
        total = sum(c.get("total", 0) for c in (manifest.get("cells") or {}).values())
        said = [f"{sum(adopted['cells'].values())} of its {total} cells were taken with `--reuse-cells` from "
                f"{_run(adopted)}"]
        while (adopted := adopted.get("adopted")) and sum(adopted["cells"].values()):
            said.append(f"that run had itself taken {sum(adopted['cells'].values())} of its cells from {_run(adopted)}")
        lines[-1:-1] = ["; ".join(said) + ". The rest were computed here."]
    instrument = read_instrument(run_dir) if run_dir is not None else None
    if instrument:
        lines += [instrument_summary(instrument), ""]
    return lines


def _run(adopted: dict) -> str:
    theirs = adopted.get("git") or {}
    dirty = " (dirty)" if theirs.get("dirty") else ""
    return f"the run `{adopted['from']}` (hash `{adopted['hash']}`, commit `{theirs.get('commit')}`{dirty})"


def write_report(run_dir: Path, lines: list[str]) -> str:
    """Write ``lines`` as ``run_dir/report.md`` (atomically) and return the markdown."""
    md = "\n".join(lines)
    atomic_write_text(run_dir / "report.md", md)
    return md


# No creation date in the PDF, so a rebuilt figure is byte-identical (the PNG carries none anyway).
PDF_METADATA = {"CreationDate": None}
# TrueType fonts in the PDF (Type 3, matplotlib's default, is refused by IEEE PDF eXpress and others);
# the DPI is that of any rasterized artist in it.
PDF_RC = {"pdf.fonttype": 42}
PDF_DPI = 300


def save_fig(fig, path: Path) -> Path:
    """Save ``fig`` as a PNG at ``path`` (110 dpi) and as a PDF twin beside it (``path`` with ``.pdf``), each
    atomically; close the figure and return ``path``. The PNG is saved first, as it was before the twin."""
    path = Path(path)
    out = atomic_write(path, lambda p: fig.savefig(p, dpi=110, format="png"))
    with matplotlib.rc_context(PDF_RC):
        atomic_write(path.with_suffix(".pdf"),
                     lambda p: fig.savefig(p, dpi=PDF_DPI, format="pdf", metadata=PDF_METADATA))
    plt.close(fig)
    return out


def fmt_number(x: float, digits: int = 1) -> str:
    """``x`` with ``digits`` decimals, "NA" when it is not finite."""
    return f"{x:.{digits}f}" if np.isfinite(x) else "NA"


def fmt_interval(lo: float, hi: float, digits: int = 1) -> str:
    """``[lo, hi]`` with ``digits`` decimals, "NA" unless both ends are finite."""
    return f"[{lo:.{digits}f}, {hi:.{digits}f}]" if np.isfinite(lo) and np.isfinite(hi) else "NA"


def md_cell(text) -> str:
    """``text`` for a markdown table cell, its pipes escaped (``CRITIC:sum_mm | steps`` stays one cell)."""
    return str(text).replace("|", "\\|")
