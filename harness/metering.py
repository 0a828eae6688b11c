"""Which meters measure a run, with which parameters, and measuring it.

Every meter that measures all runs (``always``, true unless a meter says
otherwise: ``ledger``), those the solver asks for (``Solver.meters``) and
those the user asks for (``harness run --meter NAME:KEY=VALUE,...``, an
experiment's ``meters``), each with its parameters. Meter parameters change
figures, not runs: they are no part of the run key; the metrics of a run keep
which parameters produced them (``meter_params``), so a recorded run lacking a
requested meter's figures, or measured with other parameters, can be told
(``unmeasured``) and measured again (``campaign.remeasure``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from . import plugins
from .errors import HarnessError, ParameterError
from .interfaces import Meter, Solver, Statistic, parse_texts
from .model import Instance
from .runner import RunResult


def always_on(meter_cls: type[Meter]) -> bool:
    """Whether ``meter_cls`` measures every run: true unless it declares
    ``always = False`` (a meter with choices to make, such as ``fov``, measures
    only the runs it is asked for)."""
    return bool(getattr(meter_cls, "always", True))


@dataclass(frozen=True)
class MeterSpec:
    """A meter and the parameters it measures with (resolved: every one present)."""

    meter: type[Meter]
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.meter.name

    def build(self) -> Meter:
        return self.meter(**self.params)


def defaults(meter_cls: type[Meter]) -> dict[str, Any]:
    """Every parameter of ``meter_cls`` at its default (what ``meter_cls().params`` holds)."""
    return {key: parameter.default for key, parameter in meter_cls.parameters.items()}


def meter_spec(name: str, given: dict[str, Any]) -> MeterSpec:
    """The meter called ``name`` with the typed values ``given`` checked and the
    rest defaulted; an unknown meter or parameter, or a refused value, is one
    ``HarnessError`` (a ``ParameterError`` for a value)."""
    meter_cls = plugins.METERS.get(name)
    return MeterSpec(meter_cls, meter_cls(**given).params)


def split_meter(text: str) -> tuple[str, dict[str, str]]:
    """``NAME`` or ``NAME:KEY=VALUE,KEY=VALUE`` as the name and the value texts;
    ``ValueError`` when a pair is not ``KEY=VALUE``."""
    name, colon, rest = text.partition(":")
    texts: dict[str, str] = {}
    for pair in (part.strip() for part in rest.split(",")) if colon else ():
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise ValueError("expected NAME or NAME:KEY=VALUE,KEY=VALUE")
        texts[key.strip()] = value.strip()
    return name.strip(), texts


def parse_meter(text: str) -> MeterSpec:
    """``--meter NAME`` or ``--meter NAME:KEY=VALUE,KEY=VALUE`` (values read as
    the parameters' types, like ``--param``)."""
    try:
        name, texts = split_meter(text)
    except ValueError as error:
        raise HarnessError(f"--meter {text!r}: {error}") from None
    try:
        meter_cls = plugins.METERS.get(name)
        return meter_spec(name, parse_texts(meter_cls.parameters, texts))
    except ParameterError as error:
        shown = str(error.value) if str(error.value).isprintable() else repr(error.value)
        raise HarnessError(f"--meter {name}:{error.name}={shown}: expected {error.expected}") from None
    except HarnessError as error:
        raise HarnessError(f"--meter {text}: {error}") from None


def meters(solver_cls: type[Solver] | None = None, requested: Sequence[MeterSpec] = ()) -> tuple[MeterSpec, ...]:
    """The meters of a run, each once: every available always-on meter, then
    those ``solver_cls`` asks for (``meters``: names, measured with their
    defaults), then ``requested`` (whose parameters win). A meter a solver asks
    for that is not registered or not available is one ``HarnessError``."""
    chosen = {name: MeterSpec(cls, defaults(cls)) for name, cls in plugins.METERS.available().items() if always_on(cls)}
    asked: tuple[str, ...] = getattr(solver_cls, "meters", ())
    for name in asked:
        if name not in chosen and solver_cls is not None:
            chosen[name] = _asked(solver_cls, name)
    for spec in requested:
        chosen[spec.name] = spec
    return tuple(chosen.values())


def _asked(solver_cls: type[Solver], name: str) -> MeterSpec:
    try:
        return meter_spec(name, {})
    except HarnessError as error:
        raise HarnessError(f"solver {solver_cls.name}: asks for meter {name}: {error}") from None


def requested_once(specs: Sequence[MeterSpec], where: str) -> tuple[MeterSpec, ...]:
    """``specs`` as given, refusing a meter named twice (its figures would clash)."""
    names = [spec.name for spec in specs]
    twice = next((name for name in names if names.count(name) > 1), None)
    if twice is not None:
        raise HarnessError(f"{where}: meter {twice} is given twice; give each meter once")
    return tuple(specs)


def figures(specs: Sequence[MeterSpec] | None = None) -> tuple[Statistic, ...]:
    """Every figure the meters declare (the store gives each a column); default: the always-on meters'."""
    return tuple(figure for spec in (meters() if specs is None else specs) for figure in spec.meter.figures)


#: The key of the metrics a run keeps for meters that raised: meter name -> message.
METER_ERRORS = "meter_errors"


#: The key of the metrics that names each meter that measured the run, with its parameters.
METER_PARAMS = "meter_params"


def measure(instance: Instance, result: RunResult, specs: Sequence[MeterSpec] | None = None) -> dict[str, Any]:
    """Every meter's figures for one run, merged (``specs``; default: the
    always-on meters), with each meter's parameters under ``meter_params``.
    A run that died before it reported its ledger has no figures: nothing was
    measured, so nothing is stored as zero. A meter that raises has its
    figures left out (stored as missing, not as zero) and its message kept
    under ``meter_errors``: the run itself is the solver's and is kept."""
    if result.ledger is None:
        return {}
    measured: dict[str, Any] = {}
    errors: dict[str, str] = {}
    used: dict[str, dict[str, Any]] = {}
    for spec in meters() if specs is None else specs:
        try:
            figures = spec.build().measure(instance, result.paths, result.ledger)
            _check_figures(spec.meter, figures)
        except Exception as error:  # the meter's bug: the run is kept, the metric marked failed
            errors[spec.name] = f"{type(error).__name__}: {error}"
            continue
        measured.update(figures)
        used[spec.name] = spec.params
    measured[METER_PARAMS] = used
    if errors:
        measured[METER_ERRORS] = errors
    return measured


def _check_figures(meter_cls: type[Meter], figures: object) -> None:
    """Refuse (``TypeError``) what the store could not keep as the meter
    declared it: a figure that is not a number, a breakdown that is not a
    mapping from keys to numbers."""
    if not isinstance(figures, dict):
        raise TypeError(f"measure() returned {type(figures).__name__}, not a dict")
    for figure in meter_cls.figures:
        value = figures.get(figure.name)
        values = value.values() if figure.breakdown and isinstance(value, dict) else [value]
        if (figure.breakdown and not isinstance(value, dict | None)) or not all(_is_number(v) for v in values):
            raise TypeError(
                f"figure {figure.name} is {value!r}, not {'a breakdown of ' if figure.breakdown else 'a '}number"
            )


def _is_number(value: object) -> bool:
    return value is None or (isinstance(value, int | float) and not isinstance(value, bool))


def unmeasured(metrics: dict[str, Any], specs: Sequence[MeterSpec]) -> list[MeterSpec]:
    """The ``specs`` a recorded run's ``metrics`` were not measured with, or
    with other parameters. A run recorded before metrics named their meters'
    parameters counts as measured by a meter whose figures it has, at the
    meter's defaults."""
    used = metrics.get(METER_PARAMS, {})
    return [spec for spec in specs if not _measured(spec, metrics, used)]


def _measured(spec: MeterSpec, metrics: dict[str, Any], used: dict[str, Any]) -> bool:
    if spec.name in used:
        return bool(used[spec.name] == spec.params)
    declared = [figure.name for figure in spec.meter.figures]
    return bool(declared) and all(name in metrics for name in declared) and spec.params == defaults(spec.meter)


def merged(old: dict[str, Any], fresh: dict[str, Any], remeasured: Sequence[MeterSpec]) -> dict[str, Any]:
    """``old`` metrics with the ``remeasured`` meters' figures, parameters and errors replaced by ``fresh`` ones."""
    names = {spec.name for spec in remeasured}
    stale = {figure.name for spec in remeasured for figure in spec.meter.figures}
    merged = {key: value for key, value in old.items() if key not in stale and key not in (METER_PARAMS, METER_ERRORS)}
    merged.update({key: value for key, value in fresh.items() if key not in (METER_PARAMS, METER_ERRORS)})
    for part in (METER_PARAMS, METER_ERRORS):
        kept = {name: value for name, value in old.get(part, {}).items() if name not in names}
        kept.update(fresh.get(part, {}))
        if kept or part == METER_PARAMS:
            merged[part] = dict(sorted(kept.items()))
    return merged
