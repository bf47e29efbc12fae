"""Typed config dataclasses to and from JSON, and `a.b=value` command-line overrides."""

from __future__ import annotations

import dataclasses
import json
import os
import typing
from pathlib import Path

from mjxfoot.errors import MjxfootError


class ConfigError(MjxfootError):
    """A malformed config file or override."""


def to_dict(cfg) -> dict:
    return dataclasses.asdict(cfg)


def from_dict(cls, doc: dict, source: str = "config"):
    """Rebuild a (nested) frozen dataclass; unknown keys are an error, missing keys default
    (to `cls.LEGACY_DEFAULTS` first: what a config saved before the key existed meant)."""
    if not isinstance(doc, dict):
        raise ConfigError(f"{source}: expected a mapping for {cls.__name__}, got {doc!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(doc) - names
    if unknown:
        raise ConfigError(f"{source}: unknown {cls.__name__} field(s) {sorted(unknown)}; "
                          f"known: {sorted(names)}")
    kw = {k: _positive(cls, k, _coerce(hints[k], v, f"{source}.{k}"), f"{source}.{k}")
          for k, v in doc.items()}
    legacy = {k: v for k, v in getattr(cls, "LEGACY_DEFAULTS", {}).items() if k not in doc}
    return cls(**legacy, **kw)


def _coerce(tp, value, where: str):
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, where)
    origin = typing.get_origin(tp)
    if origin is tuple:
        (item, *_rest) = typing.get_args(tp)
        if isinstance(value, str):
            # "512,256", "[512, 256]" and "(512,)" all mean the same tuple.
            value = [v for v in value.strip().strip("[]()").split(",") if v.strip()]
        return tuple(_coerce(item, v, where) for v in value)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return None if value in (None, "None", "none") else _coerce(args[0], value, where)
    try:
        if tp is bool and isinstance(value, str):
            if value.lower() not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError(value)
            return value.lower() in ("true", "1", "yes")
        if tp in (int, float, str, bool):
            return tp(value) if not (tp is int and isinstance(value, str)) else int(float(value))
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{where}: {value!r} is not a valid {tp.__name__}") from e
    return value


def override_key(assignment: str) -> str:
    """The field an `--set` assignment `key=value` names."""
    return assignment.split("=", 1)[0].strip()


def override(cfg, assignment: str):
    """Apply one `section.field=value` override to a frozen dataclass tree."""
    if "=" not in assignment:
        raise ConfigError(f"override {assignment!r}: expected key=value, e.g. ppo.worlds=2048")
    key, value = assignment.split("=", 1)
    return _set(cfg, key.strip().split("."), value.strip(), key)


def _set(cfg, path: list[str], value: str, full: str):
    names = {f.name for f in dataclasses.fields(cfg)}
    head = path[0]
    if head not in names:
        raise ConfigError(f"override {full!r}: {type(cfg).__name__} has no field {head!r}; "
                          f"fields: {sorted(names)}")
    current = getattr(cfg, head)
    if len(path) > 1:
        if not dataclasses.is_dataclass(current):
            raise ConfigError(f"override {full!r}: {head!r} is not a section")
        return dataclasses.replace(cfg, **{head: _set(current, path[1:], value, full)})
    tp = typing.get_type_hints(type(cfg))[head]
    return dataclasses.replace(cfg, **{head: _positive(type(cfg), head, _coerce(tp, value, full),
                                                       full)})


def _positive(cls, name: str, value, where: str):
    """A count the config class lists in `POSITIVE` (worlds, steps, ...) must be at least 1:
    0 or a negative one fails deep inside a compiled program, far from the input."""
    if name in getattr(cls, "POSITIVE", ()) and not (isinstance(value, int) and value >= 1):
        default = getattr(cls(), name)
        raise ConfigError(f"{where}={value!r}: must be a whole number of at least 1 (default "
                          f"{default}), e.g. {where}={default}")
    return value


def save_json(doc: dict, path: str | os.PathLike) -> None:
    """Write atomically: a reader never sees half a file, a crash never loses the old one."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1, default=str))
    os.replace(tmp, path)


def load_json(path: str | os.PathLike) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError as e:
        raise ConfigError(f"{path}: no such file") from e
    except ValueError as e:
        raise ConfigError(f"{path}: not valid JSON ({e})") from e
