"""Run settings by the names of a spec file, turned into the gRPC ``RunSpec``."""

from __future__ import annotations

from typing import Any, Dict, Mapping

from google.protobuf import json_format

from praxis.errors import PraxisError
from praxis.v1 import control_pb2 as pb

# Fields a spec file may set to "auto" (0 on the wire).
_AUTO = {"actors", "learner_threads"}


def nest(settings: Mapping[str, Any]) -> Dict[str, Any]:
    """Dotted names (``"ppo.clip"``) as nested tables (``{"ppo": {"clip": ...}}``), merged
    with tables given as dicts; a name given twice is an error naming it."""
    nested: Dict[str, Any] = {}
    for name, value in settings.items():
        parts = name.split(".")
        if isinstance(value, Mapping):
            for key, inner in nest(value).items():
                parts_inner = parts + key.split(".")
                _put(nested, parts_inner, inner, name)
            continue
        _put(nested, parts, value, name)
    return nested


def _put(table: Dict[str, Any], parts: list, value: Any, name: str) -> None:
    for part in parts[:-1]:
        inner = table.setdefault(part, {})
        if not isinstance(inner, dict):
            raise PraxisError("INVALID_ARGUMENT", f"{name} = {value!r}: {part} is a value, not a table", field=name)
        table = inner
    if parts[-1] in table and not isinstance(table[parts[-1]], dict):
        raise PraxisError("INVALID_ARGUMENT", f"{name} = {value!r}: given twice", field=name)
    if isinstance(value, dict) and isinstance(table.get(parts[-1]), dict):
        table[parts[-1]].update(value)
    else:
        table[parts[-1]] = value


def run_spec(**settings: Any) -> pb.RunSpec:
    """A ``RunSpec`` of settings named as in a spec file: ``task="slippery_push"``,
    ``epochs=20``, ``actors="auto"``, ``ppo={"clip": 0.1}`` or ``**{"ppo.clip": 0.1}``.

    A name the spec has not, or a value of the wrong type, raises :class:`PraxisError`
    naming it; values themselves are checked by the server, which names every bad one.
    """
    nested = nest(settings)
    for name in _AUTO:
        if nested.get(name) == "auto":
            nested[name] = 0
    spec = pb.RunSpec()
    try:
        json_format.ParseDict(nested, spec)
    except json_format.ParseError as error:
        text = str(error)
        field = _unknown_field(text, nested)
        raise PraxisError("INVALID_ARGUMENT", f"{field or 'settings'} = ...: {text}", field=field) from None
    return spec


def _unknown_field(text: str, nested: Mapping[str, Any]) -> Any:
    """The dotted setting a protobuf parse error is about, found by its last name."""
    for name in _dotted(nested):
        last = name.split(".")[-1]
        if f'"{last}"' in text or f"{last} field" in text:
            return name
    return None


def _dotted(table: Mapping[str, Any], prefix: str = ""):
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            yield from _dotted(value, name + ".")
        yield name
