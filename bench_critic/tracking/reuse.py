"""Growing a study: a planning run takes the cells another run of the same study already computed.

``bench-critic run SCENARIO --reuse-cells DONOR`` (a run directory holding ``cells/``): a study grown from 20 to 50
plan seeds, or given one more arm, computes only its new cells. A donor's cell is taken when

- the two resolved scenarios are identical but for ``planning.seeds``, ``planning.variants``, ``description`` and
  the executor (``execution``: no part of a result);
- the cell's variant is in both runs with the identical specification (a cell's key is its plan id,
  ``<variant>/g<goal>/s<seed>``, and a plan seed's draws do not depend on how many seeds the run has);
- the other variants make no difference to the cell: every plan is scored by the yardstick critic (H-CRITIC) where
  some variant plans with it, so both runs have one or neither;
- both runs plan with the same artifacts (the manifest's ``cache_keys``) from the same start state (checked when
  the run has prepared them, before any cell is taken);
- the donor ran on the same CPU model with the same package versions: trained weights and the search's floating
  point differ between CPUs, so cells from another machine would not be the cells this run computes.

Adopted cells are copied into this run's own ``cells/`` (so ``--resume`` and the tables need the donor no more) with
the cost they were measured at, and the manifest's ``adopted`` records the donor's path, hash, commit and how many
cells came from it; the report says so. The donor's commit may differ from this run's: the manifest keeps both.
"""

from __future__ import annotations

import json
from pathlib import Path

from bench_critic.scenario import Scenario
from bench_critic.tracking.provenance import host_info, package_versions

# Fields a donor may differ in; everything else of the resolved scenario must be identical.
FREE = ("description", "execution")  # the executor and its workers are no part of a result (nor of the hash)
FREE_PLANNING = ("seeds", "variants")


class Donor:
    """The cells of the run in ``path`` that a run of ``sc`` may adopt (``ValueError`` when it may adopt none)."""

    def __init__(self, path: str | Path, sc: Scenario):
        from bench_critic.tracking.rundir import read_manifest

        self.path = Path(path)
        where = f"--reuse-cells {self.path}"
        try:
            self.manifest = read_manifest(self.path)
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None
        if self.manifest.get("kind") != "planning" or sc.kind != "planning":
            raise ValueError(f"{where}: cells are reused between planning runs only (this run's kind is "
                             f"{sc.kind!r}, the donor's {self.manifest.get('kind')!r})")
        self.variants = _shared_variants(where, self.manifest["resolved"], sc.model_dump(mode="json"))
        mine = {"cpu": host_info()["cpu"], "packages": package_versions()}
        theirs = {"cpu": self.manifest.get("host", {}).get("cpu"), "packages": self.manifest.get("packages")}
        for field in mine:
            if mine[field] != theirs[field]:
                raise ValueError(f"{where}: its manifest's {field} is {theirs[field]!r}, this machine's "
                                 f"{mine[field]!r}: cells computed elsewhere are not the cells this run computes")
        self.cells: dict[str, dict[str, Path]] = {}  # store name -> key -> the stored cell's file
        for store in sorted((self.path / "cells").glob("*")):
            found = {}
            for file in sorted(store.glob("*.json")):
                try:
                    key = json.loads(file.read_text()).get("key")
                except ValueError:
                    continue  # what a killed writer left: not a cell
                if isinstance(key, str) and key.rsplit("/", 2)[0] in self.variants:  # names hold no "/"
                    found[key] = file
            self.cells[store.name] = found
        if not any(self.cells.values()):
            raise ValueError(f"{where}: holds no cells of the variants both runs share ({sorted(self.variants)})")
        self.taken: dict[str, int] = {}

    def take(self, store: str, key: str, manifest: dict) -> str | None:
        """The donor's stored cell ``key`` of ``store`` (its JSON text), or None; ``manifest`` is this run's, whose
        ``cache_keys`` and ``start_state`` must be the donor's."""
        file = self.cells.get(store, {}).get(key)
        if file is None:
            return None
        for field in ("cache_keys", "start_state"):
            if manifest.get(field) != self.manifest.get(field):
                at = _first_difference(self.manifest.get(field), manifest.get(field), field)
                raise ValueError(f"--reuse-cells {self.path}: the donor planned with other artifacts: {at}")
        self.taken[store] = self.taken.get(store, 0) + 1
        return file.read_text()

    def record(self, previous: dict | None = None) -> dict:
        """What the manifest's ``adopted`` says; ``previous``, the run's record before a resume (its adopted cells
        are stored already, so not taken again), is counted in where it names this donor."""
        cells = dict(self.taken)
        if previous and previous.get("hash") == self.manifest.get("hash"):
            for store, n in previous.get("cells", {}).items():
                cells[store] = cells.get(store, 0) + n
        out = {"from": str(self.path), "hash": self.manifest.get("hash"), "git": self.manifest.get("git"),
               "cells": cells}
        if self.manifest.get("adopted"):  # the donor grew from another run in turn: where its own cells came from
            out["adopted"] = self.manifest["adopted"]
        return out


def reused_cells(path: str | None, sc: Scenario, out: Path | None = None) -> Donor | None:
    """``--reuse-cells``: the run whose cells a run of ``sc`` (into ``out``) adopts, if any; a ScenarioError saying
    why it cannot."""
    from bench_critic.scenario import ScenarioError

    if path is not None and out is not None and Path(path).resolve() == Path(out).resolve():
        raise ScenarioError(f"--reuse-cells {path}: the run's own directory (--out); give another run's, or --resume "
                            "to continue this one")
    try:
        return None if path is None else Donor(path, sc)
    except ValueError as err:
        raise ScenarioError(str(err)) from None


def _shared_variants(where: str, donor: dict, mine: dict) -> set[str]:
    """The variants whose cells may pass from ``donor``'s resolved scenario to ``mine`` (identical specifications);
    ``ValueError`` naming the first other field that differs."""
    def rest(resolved: dict) -> dict:
        out = {k: v for k, v in resolved.items() if k not in FREE}
        out["planning"] = {k: v for k, v in resolved.get("planning", {}).items() if k not in FREE_PLANNING}
        return out

    a, b = rest(donor), rest(mine)
    if a != b:
        field = _first_difference(a, b)
        free = ", ".join([*(f"planning.{k}" for k in FREE_PLANNING), *FREE])
        raise ValueError(f"{where}: the donor's scenario differs in {field} (only {free} may differ)")

    def named(v) -> str:  # a built-in variant is resolved as its name, a scenario's own as its specification
        return v if isinstance(v, str) else v["name"]

    theirs = {named(v): v for v in donor["planning"]["variants"]}
    shared = {named(v) for v in mine["planning"]["variants"] if theirs.get(named(v)) == v}
    if not shared:
        raise ValueError(f"{where}: no variant is in both runs with the same specification")
    for what, depends in DEPENDS_ON_ALL_VARIANTS.items():  # what a cell holds because of the other variants
        if depends(donor["planning"]["variants"]) != depends(mine["planning"]["variants"]):
            raise ValueError(f"{where}: the donor's variants differ from this run's in {what}, which every cell "
                             "depends on")
    return shared


def _yardstick(variants: list) -> bool:
    """Whether some variant plans with the yardstick critic, which then scores every plan (``run_cell``)."""
    from bench_critic.plan_names import shorthand
    from bench_critic.planning.config import YARDSTICK

    return any((shorthand(v) if isinstance(v, str) else v).get("critic") == YARDSTICK for v in variants)


DEPENDS_ON_ALL_VARIANTS = {"whether some variant plans with H-CRITIC (the yardstick that scores every plan)":
                           _yardstick}


def _first_difference(a, b, at: str = "") -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                return _first_difference(a.get(k), b.get(k), f"{at}.{k}" if at else k)
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            if x != y:
                return _first_difference(x, y, f"{at}[{i}]")
    return f"{at} ({a!r} there, {b!r} here)"
