"""Benchmark entries and the registry behind ``make(id)`` (after gymnasium's registry).

A benchmark entry bundles a system, its default input specification and its named
requirements. A module registers a *factory* ``factory(**overrides) -> Benchmark`` under an
id; :func:`make` calls it, so every ``make`` builds a fresh entry and overrides of the
system parameters (frozen dataclasses with units) reach the model.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, TypeVar

from stlfalsify.errors import STLSyntaxError, UnknownNameError, UnknownSignalError
from stlfalsify.signals import InputSpec
from stlfalsify.systems.base import System

if TYPE_CHECKING:
    from stlfalsify.stl import Formula

_ID = re.compile(r"[a-z0-9][a-z0-9.-]*")

P = TypeVar("P")
BenchmarkFactory = Callable[..., "Benchmark"]


@dataclass(frozen=True)
class Benchmark:
    """A system under test with its default search space and its requirements.

    Attributes
    ----------
    id:
        Registry id, lower case, ``[a-z0-9][a-z0-9.-]*`` (e.g. ``acc-td3``).
    system:
        The :class:`~stlfalsify.systems.base.System`.
    inputs:
        Default :class:`~stlfalsify.signals.InputSpec`; its inputs are the system's, in order.
    spec_texts:
        Requirement name -> STL text (``S1`` ... and variants such as ``S1-rq2``).
    description:
        One paragraph for ``stlfalsify list`` / ``show``.
    params:
        The system parameters the entry was built with (a frozen dataclass), if any.
    """

    id: str
    system: System
    inputs: InputSpec
    spec_texts: Mapping[str, str]
    description: str = ""
    params: Any = field(default=None, compare=False)
    _formulas: dict[str, Formula] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        check_id(self.id)
        if not isinstance(self.system, System):
            raise TypeError(f"benchmark {self.id!r}: system {self.system!r} is not a System")
        if not isinstance(self.inputs, InputSpec):
            raise TypeError(f"benchmark {self.id!r}: inputs must be an InputSpec")
        system_inputs = tuple(s.name for s in self.system.inputs)
        if self.inputs.input_names != system_inputs:
            raise ValueError(
                f"benchmark {self.id!r}: the input spec covers "
                f"({', '.join(self.inputs.input_names)}) but the system takes "
                f"({', '.join(system_inputs)}), in this order"
            )
        texts = dict(self.spec_texts)
        for name, text in texts.items():
            if not (isinstance(name, str) and name and isinstance(text, str)):
                raise TypeError(f"benchmark {self.id!r}: spec_texts must map names to str")
        object.__setattr__(self, "spec_texts", MappingProxyType(texts))

    @property
    def specs(self) -> Mapping[str, Formula]:
        """Requirement name -> parsed formula (read-only; each text parsed once, lazily).

        See :meth:`spec` for the errors.
        """
        return MappingProxyType({name: self.spec(name) for name in self.spec_texts})

    def spec(self, name: str) -> Formula:
        """The requirement ``name``, parsed on first use.

        Raises :class:`~stlfalsify.errors.UnknownNameError` listing the requirements,
        :class:`~stlfalsify.errors.STLSyntaxError` naming the requirement, or
        :class:`~stlfalsify.errors.UnknownSignalError` when the formula refers to a signal
        that the system neither takes nor produces.
        """
        if name in self._formulas:
            return self._formulas[name]
        if name not in self.spec_texts:
            raise UnknownNameError(f"requirement of {self.id}", name, self.spec_texts)
        from stlfalsify.stl import parse

        try:
            formula = parse(self.spec_texts[name])
        except STLSyntaxError as exc:
            raise STLSyntaxError(
                f"requirement {name!r} of {self.id}: {exc.reason}", exc.text, exc.line, exc.column
            ) from None
        available = {s.name for s in self.system.inputs} | set(self.system.outputs)
        missing = sorted(formula.signals - available)
        if missing:
            raise UnknownSignalError(missing, available)
        self._formulas[name] = formula
        return formula


_REGISTRY: dict[str, BenchmarkFactory] = {}


def check_id(id: str) -> str:
    """Return ``id`` if it is a valid benchmark id, else raise ``ValueError``."""
    if not isinstance(id, str) or not _ID.fullmatch(id):
        raise ValueError(
            f"invalid benchmark id {id!r}: use lower-case letters, digits, '.' and '-', "
            "starting with a letter or digit (e.g. 'acc-td3')"
        )
    return id


def register(id: str, factory: BenchmarkFactory, *, overwrite: bool = False) -> None:
    """Register ``factory(**overrides) -> Benchmark`` under ``id``.

    Registering an id twice raises ``ValueError`` unless ``overwrite=True``.
    """
    check_id(id)
    if not callable(factory):
        raise TypeError(f"benchmark {id!r}: factory must be callable, got {factory!r}")
    if id in _REGISTRY and not overwrite:
        raise ValueError(f"benchmark {id!r} is already registered (pass overwrite=True)")
    _REGISTRY[id] = factory


def list_benchmarks() -> list[str]:
    """The registered ids, sorted."""
    return sorted(_REGISTRY)


def make(id: str, **overrides: Any) -> Benchmark:
    """A fresh :class:`Benchmark` for ``id``, with system parameters replaced by ``overrides``.

    An unknown id or an unknown parameter raises
    :class:`~stlfalsify.errors.UnknownNameError` listing the choices.
    """
    try:
        factory = _REGISTRY[id]
    except (KeyError, TypeError):
        raise UnknownNameError("benchmark", str(id), _REGISTRY) from None
    _check_overrides(id, factory, overrides)
    bench = factory(**overrides)
    if not isinstance(bench, Benchmark):
        raise TypeError(f"the factory of {id!r} returned {type(bench).__name__}, not Benchmark")
    return bench if bench.id == id else dataclasses.replace(bench, id=id)


def replace_params(params: P, overrides: Mapping[str, Any], *, benchmark: str) -> P:
    """``dataclasses.replace(params, **overrides)``; an unknown name raises
    :class:`~stlfalsify.errors.UnknownNameError` listing the parameters of ``benchmark``.

    The helper a factory ``factory(**overrides)`` uses to reach its parameter dataclass.
    """
    allowed = [f.name for f in dataclasses.fields(params)]
    for name in overrides:
        if name not in allowed:
            raise UnknownNameError(f"{benchmark} parameter", name, allowed)
    return dataclasses.replace(params, **overrides)


def params_factory(
    id: str, defaults: Callable[[], P], build: Callable[[P], Benchmark]
) -> BenchmarkFactory:
    """The factory ``factory(**overrides)`` of ``id``: ``build`` of the parameters
    ``defaults()`` with ``overrides`` replaced (see :func:`replace_params`)."""

    def factory(**overrides: Any) -> Benchmark:
        return build(replace_params(defaults(), overrides, benchmark=id))

    name = getattr(defaults, "__name__", "parameter")
    factory.__doc__ = f"The ``{id}`` entry; ``overrides`` replace fields of {name}()."
    factory.__qualname__ = factory.__name__ = f"make_{id.replace('-', '_').replace('.', '_')}"
    return factory


def _check_overrides(id: str, factory: BenchmarkFactory, overrides: Mapping[str, Any]) -> None:
    """Check ``overrides`` against the factory's keyword parameters, unless it takes
    ``**kwargs`` (then the factory checks them, e.g. with :func:`replace_params`)."""
    try:
        parameters = inspect.signature(factory).parameters.values()
    except (TypeError, ValueError):  # no signature available (some builtins, C callables)
        return
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters):
        return
    allowed = [
        p.name
        for p in parameters
        if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    ]
    for name in overrides:
        if name not in allowed:
            raise UnknownNameError(f"{id} parameter", name, allowed)
