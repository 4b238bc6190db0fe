"""Registries: one per extension point (hands, critics, costs, planners, scenario kinds, executors).

A component registers itself in its own module -- ``@CRITICS.register("MY-CRITIC", config=MyOptions)`` --
and every list of names (CLI choices, ``bench-critic list``, scenario validation) is read from its registry.
A registry imports its built-in modules the first time it is asked (so importing the schema stays cheap and
no registry module imports its components), then the modules named in ``BENCH_CRITIC_PLUGINS``
(comma-separated, e.g. ``BENCH_CRITIC_PLUGINS=mylab.critics``; ``bench-critic --plugin MODULE`` sets it):
that is how a component outside this package takes part, also in spawned worker processes, which inherit
the environment.

A component whose module is heavy (torch, gpytorch, pybullet, ...) is registered by reference instead:
``CRITICS.register("CRITIC", Lazy("bench_critic.critics.local_gp:build_critic"), config=LocalGPOptions,
summary=...)`` in a light module describes it -- name, summary, settings model -- and its module is imported the
first time the component is used (an entry's ``obj`` read, a :class:`Lazy` called). That is how ``bench-critic
list`` and ``validate`` answer without loading any learning or physics code.

A registered config model selects a component's settings by name: :meth:`Registry.validate_config`
validates ``{"name": NAME, ...}`` against the model registered as NAME (a tagged union whose members are
whatever is registered, which a static pydantic ``Union`` cannot be when plugins add members).
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from pydantic import BaseModel

T = TypeVar("T")
PLUGINS_ENV = "BENCH_CRITIC_PLUGINS"


class RegistryError(ValueError):
    """An unknown name, or a name registered twice."""


_UNRESOLVED = object()  # a Lazy not resolved yet (None may be what it resolves to)


class Lazy:
    """A component named by ``"module:attr"``, imported the first time it is used: called (it calls the component)
    or resolved (:meth:`resolve`, what an entry's ``obj`` does)."""

    __slots__ = ("ref", "_obj")

    def __init__(self, ref: str):
        module, sep, attr = ref.partition(":")
        if not (sep and module and attr):
            raise RegistryError(f"a lazy reference is 'module:attr', got {ref!r}")
        self.ref = ref
        self._obj: Any = _UNRESOLVED

    @property
    def module(self) -> str:
        """The module the component lives in (not imported by asking)."""
        return self.ref.partition(":")[0]

    def resolve(self) -> Any:
        """The component itself (its module imported now, once)."""
        if self._obj is _UNRESOLVED:
            module, _, attr = self.ref.partition(":")
            obj: Any = importlib.import_module(module)
            try:
                for part in attr.split("."):
                    obj = getattr(obj, part)
            except AttributeError:
                raise RegistryError(f"{self.ref}: {module} has no {attr!r}") from None
            self._obj = obj
        return self._obj

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.resolve()(*args, **kwargs)

    def __reduce__(self) -> tuple:
        return Lazy, (self.ref,)

    def __repr__(self) -> str:
        return f"Lazy({self.ref!r})"


@dataclass(frozen=True)
class Entry(Generic[T]):
    """A registered component: its name, the object (class, factory or record) or a :class:`Lazy` reference to it,
    its config model, a summary and the module it lives in."""

    name: str
    target: T | Lazy
    config: type[BaseModel] | None = None
    summary: str = ""
    module: str = ""

    @property
    def obj(self) -> T:
        """The component (imported now if it was registered by reference)."""
        return self.target.resolve() if isinstance(self.target, Lazy) else self.target


_plugins_loaded: set[str] = set()
_REGISTRIES: list[Registry] = []


def load_plugins() -> list[str]:
    """Import every module named in ``BENCH_CRITIC_PLUGINS`` that is not imported yet; the names imported."""
    names = [m.strip() for m in os.environ.get(PLUGINS_ENV, "").split(",") if m.strip()]
    done = []
    for name in names:
        if name in _plugins_loaded:
            continue
        try:
            importlib.import_module(name)
        except ImportError as err:
            raise RegistryError(f"{PLUGINS_ENV}: cannot import plugin module {name!r} ({err})") from None
        _plugins_loaded.add(name)
        done.append(name)
    return done


@dataclass
class Registry(Generic[T]):
    """Components of one kind by name: the built-ins in the order of ``builtins`` (however the modules happened to
    be imported), each module's in its registration order, then everything else as registered."""

    noun: str
    builtins: tuple[str, ...] = ()
    _entries: dict[str, Entry[T]] = field(default_factory=dict)
    _loading: bool = False
    _loaded: bool = False

    def __post_init__(self) -> None:
        _REGISTRIES.append(self)

    def register(self, name: str, obj: T | Lazy | None = None, *, config: type[BaseModel] | None = None,
                 summary: str = "", replace: bool = False) -> Any:
        """Register ``obj`` (or a :class:`Lazy` reference to it) as ``name``; without ``obj``, a decorator that
        registers what it decorates."""
        if not isinstance(name, str) or not name:
            raise RegistryError(f"a {self.noun} name must be a non-empty string, got {name!r}")

        def add(o: T) -> T:
            if name in self._entries and not replace and self._entries[name].target is not o:
                raise RegistryError(f"{self.noun} {name!r} is already registered (by {self._entries[name].module})")
            if isinstance(o, Lazy):
                if not summary:  # its docstring cannot be read without importing it
                    raise RegistryError(f"{self.noun} {name!r}: a component registered by reference needs a summary")
                self._entries[name] = Entry(name, o, config, summary, o.module)
                return o
            doc = summary or (getattr(o, "__doc__", None) or "").strip().split("\n")[0]
            self._entries[name] = Entry(name, o, config, doc, getattr(o, "__module__", ""))
            return o

        return add if obj is None else add(obj)

    def unregister(self, name: str) -> None:
        """Remove ``name`` (tests that register a toy component clean up with it)."""
        self._entries.pop(name, None)

    def _load(self) -> None:
        if not self._loaded and not self._loading:
            self._loading = True
            try:
                for module in self.builtins:
                    importlib.import_module(module)
            finally:
                self._loading = False
            self._loaded = True
        load_plugins()

    def entry(self, name: str) -> Entry[T]:
        self._load()
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            raise RegistryError(f"unknown {self.noun} {name!r}; expected one of {', '.join(self.names())}") from None

    def get(self, name: str) -> T:
        """The component registered as ``name`` (an error listing the registered names if there is none)."""
        return self.entry(name).obj

    def names(self) -> tuple[str, ...]:
        return tuple(e.name for e in self.entries())

    def entries(self) -> list[Entry[T]]:
        self._load()
        rank = {m: i for i, m in enumerate(self.builtins)}
        return sorted(self._entries.values(), key=lambda e: rank.get(e.module, len(rank)))  # stable: keeps order

    def __contains__(self, name: object) -> bool:
        self._load()
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def check(self, name: str) -> str:
        """``name`` if registered, else the error (for pydantic validators)."""
        self.entry(name)
        return name

    def validate_config(self, value: Any, default: str | None = None) -> BaseModel:
        """``value`` (a mapping with ``name``, or a bare name) validated by the config model registered as its name.

        A missing ``name`` means ``default``. The result's ``name`` field holds the name (every registered config
        model declares it).
        """
        if isinstance(value, BaseModel):
            return value
        if isinstance(value, str):
            value = {"name": value}
        if not isinstance(value, dict):
            raise ValueError(f"expected a {self.noun} name or a mapping with 'name', got {type(value).__name__}")
        name = value.get("name", default)
        model = self.entry(name).config
        if model is None:
            raise RegistryError(f"{self.noun} {name!r} takes no settings")
        return model.model_validate({**value, "name": name})


def unload_plugin(module: str) -> None:
    """Forget what ``module`` registered anywhere, and the module itself (a test that registers toys cleans up)."""
    for registry in _REGISTRIES:
        for entry in [e for e in registry._entries.values() if e.module == module]:
            registry.unregister(entry.name)
    _plugins_loaded.discard(module)
    sys.modules.pop(module, None)
