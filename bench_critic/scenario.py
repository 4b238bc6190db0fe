"""Scenario files: the strict YAML schema, shared parts (``extends``), profiles, validation and hashing.

A scenario is one YAML mapping. ``extends: [parts/hand.yaml]`` merges shared parts underneath it (paths
relative to the file); ``hands: {rigid-palm: {...}}`` holds overrides for one registered hand model (its
workspace has its own size, so goals and obstacles differ); ``profiles: {quick: {...}, default: {...},
paper: {...}}`` holds overrides that scale it. Loading merges the parts, then the overrides of the hand the
scenario runs on (``hand.model``, or the caller's choice), then the chosen profile's, and validates the result
against the schema: unknown keys, wrong types and out-of-range values are errors naming the file, the
field path and what was expected.
"""

from __future__ import annotations

import functools
import json
import re
from collections.abc import Sequence
from copy import deepcopy
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import Field, ValidationError, field_validator, model_validator

from bench_critic.config_base import MAX_SEED, FieldError, PositiveInt, Strict, deep_merge
from bench_critic.critics.config import CriticsConfig
from bench_critic.data.config import DataConfig
from bench_critic.executors import EXECUTORS
from bench_critic.experiments import KINDS, study_sections
from bench_critic.experiments.config import CriticMapConfig, CriticSweepConfig, ModelSweepConfig, RankingConfig
from bench_critic.hand.config import HandConfig
from bench_critic.hashing import config_hash
from bench_critic.models.config import ModelsConfig
from bench_critic.planning.config import PlanningConfig

PROFILES = ("quick", "default", "paper")


class ScenarioError(ValueError):
    """A scenario file is unreadable or invalid. ``str(err)`` is the complete message for the user: a first line
    naming the file (``message``, with what it was loaded with in brackets: ``context``), then one indented line
    per bad field (``fields``), each naming the field's path and what was expected."""

    def __init__(self, message: str, fields: Sequence[str] = (), context: Sequence[str] = ()):
        self.message, self.fields, self.context = message, tuple(fields), tuple(context)
        head = f"{message} ({', '.join(context)})" if context else message
        lines = [f"{head}:" if fields else head, *(f"  {f}" for f in fields)]
        super().__init__("\n".join(_LONG_QUOTE.sub(lambda m: repr(_cut(m.group(1))), line) for line in lines))

    def within(self, *context: str) -> ScenarioError:
        """The same error with more ``context`` on its first line (such as the hands it holds for)."""
        return type(self)(self.message, self.fields, (*self.context, *context))


# A name or value the file gives, quoted back in a message, is cut to this many characters.
MAX_SHOWN = 60
_LONG_QUOTE = re.compile(rf"'([^'\n]{{{MAX_SHOWN + 1},}})'")


def _cut(text: str, limit: int = MAX_SHOWN) -> str:
    return text if len(text) <= limit else f"{text[:limit - 3]}..."


class ProfileNotDefined(ScenarioError):
    """The file defines no overrides for the requested (known) profile."""


class _UniqueKeyLoader(yaml.SafeLoader):
    """A safe loader that refuses a key given twice in one mapping (YAML would keep the last)."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


class ExecutionConfig(Strict):
    """Where the work runs; it never changes results, so it is not part of any cache key."""

    executor: str = "local"  # a registered executor (bench-critic list)
    workers: PositiveInt = 1
    address: str | None = None  # a running Ray cluster to join (executor ray), e.g. "auto"

    @field_validator("executor")
    @classmethod
    def _known(cls, v: str) -> str:
        return EXECUTORS.check(v)


class Scenario(Strict):
    """A resolved scenario (parts merged, profile applied)."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]+$")]
    description: str = ""
    # What `bench-critic run` does with it: a registered kind (bench_critic/experiments/, bench-critic list).
    kind: str = "collect"
    seed: Annotated[int, Field(ge=0, le=MAX_SEED)] = 0
    hand: HandConfig = HandConfig()
    data: DataConfig = DataConfig()
    models: ModelsConfig = ModelsConfig()
    critics: CriticsConfig = CriticsConfig()
    model_sweep: ModelSweepConfig | None = None
    critic_sweep: CriticSweepConfig | None = None
    critic_map: CriticMapConfig | None = None
    planning: PlanningConfig | None = None
    ranking: RankingConfig | None = None
    execution: ExecutionConfig = ExecutionConfig()
    profile: Literal[PROFILES] = "default"

    @field_validator("kind")
    @classmethod
    def _known_kind(cls, v: str) -> str:
        return KINDS.check(v)

    @model_validator(mode="after")
    def _study_section_matches_kind(self) -> Scenario:
        by_kind = study_sections()
        for section in sorted({s for sections in by_kind.values() for s in sections}):
            present = getattr(self, section) is not None
            readers = [k for k, sections in by_kind.items() if section in sections]
            if section in by_kind[self.kind] and not present:
                raise FieldError(section, f"missing: kind {self.kind!r} needs a {section} section")
            if section not in by_kind[self.kind] and present:
                raise FieldError(section, f"only read by kind {' or '.join(map(repr, readers))}, not {self.kind!r}: "
                                          "remove the section or change kind")
        return self

    def digest(self) -> str:
        """Hash of everything that determines results (execution settings excluded)."""
        return config_hash(self.model_dump(mode="json", exclude={"execution", "description"}))


# Bounds on what a scenario file may make the loader do: its size, and the number of values it holds once its
# aliases are expanded (a "billion laughs" file of nested aliases is a few hundred bytes that expand to 10^9
# values; the shipped scenarios hold a few hundred).
MAX_YAML_BYTES = 1 << 20
MAX_YAML_VALUES = 100_000


def _expanded_size(node: yaml.Node, memo: dict[int, int]) -> int:
    """How many values ``node`` holds with every alias expanded (computed without expanding: aliases share
    their node, and each node is counted once per reference through ``memo``)."""
    if id(node) in memo:
        return memo[id(node)]
    memo[id(node)] = MAX_YAML_VALUES + 1  # a node reached again while counting it is a recursive alias
    if isinstance(node, yaml.MappingNode):
        size = 1 + sum(_expanded_size(k, memo) + _expanded_size(v, memo) for k, v in node.value)
    elif isinstance(node, yaml.SequenceNode):
        size = 1 + sum(_expanded_size(v, memo) for v in node.value)
    else:
        size = 1
    memo[id(node)] = size = min(size, MAX_YAML_VALUES + 1)
    return size


def _load_bounded(path: Path, text: str):
    """``text`` parsed with the unique-key safe loader, refused when its expanded size exceeds the bound."""
    loader = _UniqueKeyLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        if _expanded_size(node, {}) > MAX_YAML_VALUES:
            raise ScenarioError(f"{path}: holds more than {MAX_YAML_VALUES:,} values once its YAML aliases are "
                                "expanded (a scenario needs a few hundred); refusing to load it")
        return loader.construct_document(node)
    finally:
        loader.dispose()


@functools.lru_cache(maxsize=64)
def _load_once(path: Path, text: str):
    """``_load_bounded`` once per file and content: ``validate`` and ``list`` read each file, and the parts it
    extends, once per hand and profile, and parsing it again was most of their time. Callers copy the result."""
    return _load_bounded(path, text)


def _read_yaml(path: Path) -> dict:
    try:
        size = path.stat().st_size
        if size > MAX_YAML_BYTES:
            raise ScenarioError(f"{path}: {size:,} bytes, more than a scenario file may hold "
                                f"({MAX_YAML_BYTES:,}); refusing to load it")
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise ScenarioError(f"{path}: not a UTF-8 text file (byte {err.start})") from None
    except OSError as err:
        raise ScenarioError(f"{path}: cannot read the scenario file ({err.strerror or err})") from None
    try:
        data = deepcopy(_load_once(path, text))
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(err, "problem", None) or str(err)
        raise ScenarioError(f"{path}: not valid YAML{where}: {problem}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: expected a YAML mapping of sections at the top level, got {type(data).__name__}")
    return data


def _resolve_parts(path: Path, seen: tuple[Path, ...] = ()) -> dict:
    path = path.resolve()
    if path in seen:
        chain = " -> ".join(str(p) for p in (*seen, path))
        raise ScenarioError(f"{path}: extends: circular reference ({chain})")
    data = _read_yaml(path)
    parts = data.pop("extends", [])
    if isinstance(parts, str):
        parts = [parts]
    if not isinstance(parts, list) or not all(isinstance(p, str) for p in parts):
        raise ScenarioError(f"{path}: extends: expected a file path or a list of file paths")
    merged: dict = {}
    for part in parts:
        part_path = path.parent / part
        if not part_path.is_file():
            raise ScenarioError(f"{path}: extends: no such file {part!r} (looked for {part_path})")
        merged = deep_merge(merged, _resolve_parts(part_path, (*seen, path)))
    return deep_merge(merged, data)


# A message shows a bad value up to MAX_SHOWN characters, never a section -- a mapping or a list of them is the
# resolved configuration, which the field's path already points into.
MAX_FIELD_LINES = 20  # a file this broken gets the first ones and a count
MAX_SETS_SHOWN = 120  # characters of --set overrides named on the first line; more are counted instead
_PYDANTIC_PREFIXES = ("Value error, ", "Assertion failed, ")


def _shown(value: Any) -> str | None:
    """A bad value as a message quotes it: a scalar or a flat list, cut to ``MAX_SHOWN``; None for a section."""
    if isinstance(value, dict) or (isinstance(value, list) and any(isinstance(v, (dict, list)) for v in value)):
        return None
    return _cut(repr(value))


def _field_line(e: dict) -> str:
    """One pydantic error as ``field.path: what was expected (got value)``."""
    loc, msg = tuple(e["loc"]), e["msg"]
    cause = (e.get("ctx") or {}).get("error")
    if isinstance(cause, FieldError):  # a model validator's error about one of its fields
        loc, msg = (*loc, *cause.field), str(cause)
    for prefix in _PYDANTIC_PREFIXES:
        msg = msg.removeprefix(prefix)
    if e["type"] == "extra_forbidden":
        msg = "unknown field (check its spelling against the schema)"
    elif e["type"] != "missing" and "input" in e and (shown := _shown(e["input"])) is not None:
        if not (isinstance(e["input"], str) and repr(e["input"]) in msg):  # a registry's message quotes it already
            msg = f"{msg} (got {shown})"
    msg = " ".join(msg.split())  # a validator's message is one line
    return f"{'.'.join(str(x) for x in loc) or '(top level)'}: {msg}"


def _format_errors(path: Path, profile: str, err: ValidationError, sets: Sequence[str] = ()) -> ScenarioError:
    """The schema's errors as one ``ScenarioError``: the file and what it was loaded with, a line per bad field."""
    lines = list(dict.fromkeys(_field_line(e) for e in err.errors()))  # a union's members may repeat a line
    if len(lines) > MAX_FIELD_LINES:
        lines = [*lines[:MAX_FIELD_LINES], f"... and {len(lines) - MAX_FIELD_LINES} more"]
    given = [f"--set {item}" for item in sets]
    if len(", ".join(given)) > MAX_SETS_SHOWN:
        given = [f"{len(sets)} --set overrides"]
    return ScenarioError(f"{path}: invalid scenario", lines, [f"profile {profile}", *given])


def _overlay(path: Path, data: dict, overrides: dict) -> dict:
    """``overrides`` (a hand's or a profile's) merged over the file's ``data``. A field the file gives as a number,
    a list or a boolean where the overrides set fields of it is an error here: merged, the overrides' mapping
    would replace the mistake and the schema would report fields the file never left out."""
    def check(base: dict, over: dict, prefix: str) -> None:
        for key, value in over.items():
            if not isinstance(value, dict) or key not in base:
                continue
            if isinstance(base[key], (list, int, float, bool)):  # a string may be a registered name's shorthand
                got = _shown(base[key]) or f"a {type(base[key]).__name__}"
                raise ScenarioError(f"{path}: {prefix}{key}: expected a mapping of its fields, got {got}")
            if isinstance(base[key], dict):
                check(base[key], value, f"{prefix}{key}.")

    check(data, overrides, "")
    return deep_merge(data, overrides)


def _pop_sections(path: Path, data: dict, key: str, known, noun: str) -> dict:
    """Pop ``data[key]``, a mapping of named override sections, checking that every name is ``known``."""
    sections = data.pop(key, {}) or {}
    if not isinstance(sections, dict):
        raise ScenarioError(f"{path}: {key}: expected a mapping of {noun} name to overrides")
    unknown = sorted(set(sections) - set(known))
    if unknown:
        raise ScenarioError(f"{path}: {key}: unknown {noun} {unknown[0]!r}; expected one of {', '.join(known)}")
    return sections


def _apply_hand(path: Path, data: dict, hand: str | None) -> dict:
    """``data`` with the ``hands`` overrides of the hand it runs on (``hand``, else its ``hand.model``)."""
    from bench_critic.hand.spec import DEFAULT_HAND, HANDS

    per_hand = _pop_sections(path, data, "hands", HANDS, "hand model")
    if hand is not None:
        data = deep_merge(data, {"hand": {"model": hand}})
    section = data.get("hand") if isinstance(data.get("hand"), dict) else {}
    model = section.get("model", DEFAULT_HAND)
    overrides = per_hand.get(model) or {} if isinstance(model, str) else {}
    if not isinstance(overrides, dict):
        raise ScenarioError(f"{path}: hands.{model}: expected a mapping of overrides")
    if "hand" in overrides and "model" in (overrides["hand"] or {}):
        raise ScenarioError(f"{path}: hands.{model}.hand.model: the section is chosen by the model, it cannot set it")
    if isinstance(model, str) and model in HANDS:  # the design's own values under everything the file says
        data = deep_merge({"hand": HANDS.get(model).overrides}, data)
    return _overlay(path, data, overrides)


def resolve_dict(path: str | Path, profile: str = "default", hand: str | None = None) -> dict:
    """The scenario as a plain dict: parts merged, the hand's and the profile's overrides applied (not yet
    validated). ``hand`` replaces the file's ``hand.model``."""
    path = Path(path)
    if profile not in PROFILES:
        raise ScenarioError(f"{path}: unknown profile {profile!r}; expected one of {', '.join(PROFILES)}")
    data = _apply_hand(path, _resolve_parts(path), hand)
    profiles = _pop_sections(path, data, "profiles", PROFILES, "profile")
    if profile != "default" and profile not in profiles:
        defined = ", ".join(["default", *sorted(profiles)])
        raise ProfileNotDefined(f"{path}: profile {profile!r} is not defined in this scenario (defined: {defined})")
    overrides = profiles.get(profile) or {}
    if not isinstance(overrides, dict):
        raise ScenarioError(f"{path}: profiles.{profile}: expected a mapping of overrides")
    if "profile" in data:
        raise ScenarioError(f"{path}: profile: set by the loader, not in the file; use profiles.<name> for overrides")
    data = _overlay(path, data, overrides)
    data["profile"] = profile
    return data


def parse_set(item: str) -> tuple[list[str], Any]:
    """``"planning.seeds=20"`` as (["planning", "seeds"], 20): the value is read as YAML (a number, a string, a
    flow list or mapping such as ``[1, 2]``); a numeric key indexes a list (``planning.goals.0.radius=3``)."""
    key, sep, text = item.partition("=")
    parts = key.strip().split(".")
    if not sep or not all(p.strip() for p in parts):
        raise ScenarioError(f"--set {item!r}: expected dotted.key=value, e.g. planning.seeds=20")
    if len(text) > 10_000:
        raise ScenarioError(f"--set {_cut(key)}: the value is longer than 10,000 characters")
    try:
        value = yaml.safe_load(text) if text.strip() else None
    except yaml.YAMLError as err:
        raise ScenarioError(f"--set {_cut(key)}: the value {_cut(text)!r} is not valid YAML "
                            f"({getattr(err, 'problem', err)})") \
            from None
    return [p.strip() for p in parts], value


def apply_sets(data: dict, sets: Sequence[str]) -> dict:
    """``data`` with each ``--set dotted.key=value`` applied (after the hand's and the profile's overrides)."""
    out = deepcopy(data)
    for item in sets:
        parts, value = parse_set(item)
        node: Any = out
        for depth, part in enumerate(parts):
            here = ".".join(parts[: depth + 1])
            last = depth == len(parts) - 1
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise ScenarioError(f"--set {_cut(item)}: {here}: expected a list index below {len(node)}")
                key: Any = int(part)
            elif isinstance(node, dict):
                key = part
            else:
                raise ScenarioError(f"--set {_cut(item)}: {'.'.join(parts[:depth])} is a value, not a section")
            if last:
                node[key] = value
            else:
                if isinstance(node, dict) and node.get(key) is None:
                    node[key] = {}  # a section the file leaves to its defaults
                node = node[key]
    return out


def load_scenario(path: str | Path, profile: str = "default", overrides: dict[str, Any] | None = None,
                  hand: str | None = None, sets: Sequence[str] = ()) -> Scenario:
    """Load, merge, apply ``hand`` (a registered hand model, else the file's), ``profile``, optional extra
    ``overrides`` and the command line's ``sets`` (``dotted.key=value``), and validate a scenario file.

    Raises:
        ScenarioError: with one message naming the file, each bad field's path and what was expected.
    """
    path = Path(path)
    data = resolve_dict(path, profile, hand)
    if overrides:
        data = deep_merge(data, overrides)
    if sets:
        try:
            if any(parse_set(item)[0][0] == "profile" for item in sets):
                raise ScenarioError("--set profile: choose the profile with --profile")
            data = apply_sets(data, sets)
        except ScenarioError as err:  # an override that does not fit this file: name the file
            raise ScenarioError(f"{path}: {err.message}", err.fields, err.context) from None
    try:
        # Strict JSON-mode validation: YAML lists may fill tuples, but "40" is no integer, 12.5 no
        # count and "yes" no boolean -- no silent coercion.
        return Scenario.model_validate_json(json.dumps(data), strict=True)
    except ValidationError as err:
        raise _format_errors(path, profile, err, sets) from None
