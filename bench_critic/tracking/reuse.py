"""Growing a study: a planning run takes the cells another run of the same study already computed.

``bench-critic run SCENARIO --reuse-cells DONOR`` (a run directory holding ``cells/``): a study grown from 20 to 50
plan seeds, or given one more arm, computes only its new cells. A donor's cell is taken when

- the two resolved scenarios are identical but for ``planning.seeds``, ``planning.variants`` and ``description``;
- the cell's variant is in both runs with the identical specification (a cell's key is its plan id,
  ``<variant>/g<goal>/s<seed>``, and a plan seed's draws do not depend on how many seeds the run has);
- both runs plan with the same artifacts (the manifest's ``cache_keys``) from the same start state;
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
FREE = ("description",)
FREE_PLANNING = ("seeds", "variants")


class Donor:
    """The cells of the run in ``path`` that a run of ``sc`` may adopt (``ValueError`` when it may adopt none)."""

    def __init__(self, path: str | Path, sc: Scenario):
        from bench_critic.tracking.rundir import read_manifest

        self.path = Path(path)
        self.manifest = read_manifest(self.path)
        where = f"--reuse-cells {self.path}"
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
        self.cells: dict[str, dict[str, str]] = {}  # store name -> key -> the stored cell's text
        for store in sorted((self.path / "cells").glob("*")):
            found = {}
            for file in sorted(store.glob("*.json")):
                text = file.read_text()
                try:
                    key = json.loads(text).get("key")
                except ValueError:
                    continue  # what a killed writer left: not a cell
                if isinstance(key, str) and key.rsplit("/", 2)[0] in self.variants:
                    found[key] = text
            self.cells[store.name] = found
        if not any(self.cells.values()):
            raise ValueError(f"{where}: holds no cells of the variants both runs share ({sorted(self.variants)})")
        self.taken: dict[str, int] = {}

    def take(self, store: str, key: str, manifest: dict) -> str | None:
        """The donor's stored cell ``key`` of ``store`` (its JSON text), or None; ``manifest`` is this run's, whose
        ``cache_keys`` and ``start_state`` must be the donor's."""
        text = self.cells.get(store, {}).get(key)
        if text is None:
            return None
        for field in ("cache_keys", "start_state"):
            if manifest.get(field) != self.manifest.get(field):
                raise ValueError(f"--reuse-cells {self.path}: the donor's {field} is {self.manifest.get(field)!r}, "
                                 f"this run's {manifest.get(field)!r}: its cells were planned with other artifacts")
        self.taken[store] = self.taken.get(store, 0) + 1
        return text

    def record(self) -> dict:
        """What the manifest's ``adopted`` says."""
        out = {"from": str(self.path), "hash": self.manifest.get("hash"), "git": self.manifest.get("git"),
               "cells": dict(self.taken)}
        if self.manifest.get("adopted"):  # the donor grew from another run in turn: where its own cells came from
            out["adopted"] = self.manifest["adopted"]
        return out


def reused_cells(path: str | None, sc: Scenario) -> Donor | None:
    """``--reuse-cells``: the run whose cells a run of ``sc`` adopts, if any; a ScenarioError saying why it cannot."""
    from bench_critic.scenario import ScenarioError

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
        raise ValueError(f"{where}: the donor's scenario differs in {field} (only planning.seeds, planning.variants "
                         "and description may differ)")
    def named(v) -> str:  # a built-in variant is resolved as its name, a scenario's own as its specification
        return v if isinstance(v, str) else v["name"]

    theirs = {named(v): v for v in donor["planning"]["variants"]}
    shared = {named(v) for v in mine["planning"]["variants"] if theirs.get(named(v)) == v}
    if not shared:
        raise ValueError(f"{where}: no variant is in both runs with the same specification")
    return shared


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
