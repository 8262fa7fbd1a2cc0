"""Typed configs: dataclass schemas, YAML files, dotted ``--set`` overrides, one-line errors.

Every schema is a (nested) dataclass. A field may carry bounds and choices through :func:`param`::

    @dataclass
    class PPOConfig:
        lr: float = param(3e-4, low=0.0, high=1.0, doc="Adam learning rate")

:func:`load_config` reads UTF-8 YAML with a ``yaml.SafeLoader`` (no object construction) that refuses
duplicate keys, applies overrides such as ``ppo.lr=1e-5`` and checks every key, type and range. Any problem
raises :class:`ConfigError` whose message names the key, the value and the source (file or ``--set``).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")


class InputError(ValueError):
    """Bad input a user gave (a config, a checkpoint, a dataset, a scene, a scenario file): the message is one line
    naming the culprit, and the CLI prints it as is (exit 2) instead of a traceback."""


class ConfigError(InputError):
    """A bad config key, type or value; the message is one line naming key, value and source."""


def param(default: Any = dataclasses.MISSING, *, low: float | None = None, high: float | None = None,
          choices: tuple | None = None, doc: str = "", default_factory: Any = dataclasses.MISSING) -> Any:
    """A dataclass field with bounds (inclusive), allowed choices and a one-line doc."""
    meta = {"low": low, "high": high, "choices": choices, "doc": doc}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda d=default: type(d)(d), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def load_config(schema: type[T], path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()
                ) -> T:
    """Build a ``schema`` instance from defaults, an optional YAML file, then ``key.sub=value`` overrides."""
    data: dict[str, Any] = {}
    source = "defaults"
    if path is not None:
        source = str(path)
        data = read_config_file(Path(path))
    for item in overrides:  # merged into the raw data first, so cross-field checks see the final values
        key, value = _parse_override(item)
        _merge_override(schema, data, key.split("."), value, full_key=key)
    return _build(schema, data, prefix="", source=source if not overrides else f"{source} + --set")


#: a config file may start from another one: ``base: finetune.yaml`` (relative to the file), then list only what
#: differs; sections merge key by key, a value (or a list) replaces the base's, and a section tagged ``!replace``
#: (e.g. ``env: !replace {}``) replaces the base's section whole
BASE_KEY = "base"
REPLACE_TAG = "!replace"


class ReplacingSection(dict):
    """A mapping tagged ``!replace`` in a config file: it replaces the base file's section instead of merging."""


def read_config_file(path: Path, _chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The raw mapping of a YAML config file, with its ``base`` chain resolved (overlay over base, recursively)."""
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not UTF-8 text (byte 0x{err.object[err.start]:02x} at offset "
                          f"{err.start}); save the config as UTF-8") from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot read the config ({err.strerror})") from None
    try:
        loaded = safe_load_unique(text)
    except DuplicateKeyError as err:
        raise ConfigError(f"{path}: {err}") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}: not valid YAML{at}: {getattr(err, 'problem', err)}") from None
    if loaded is None:
        loaded = {}
    if not isinstance(loaded, dict):
        raise ConfigError(f"{path}: top level must be a mapping, got {type(loaded).__name__}")
    if BASE_KEY not in loaded:
        return loaded
    base = loaded.pop(BASE_KEY)
    if not isinstance(base, str) or not base:
        raise ConfigError(f"{path}: '{BASE_KEY}' must name a config file (relative to {path.parent}), got {base!r}")
    base_path = (path.parent / base).resolve()
    if base_path in (*_chain, path.resolve()):
        raise ConfigError(f"{path}: '{BASE_KEY}: {base}' makes a cycle of config files")
    return _overlay(read_config_file(base_path, (*_chain, path.resolve())), loaded)


def _overlay(base: dict[str, Any], overlay: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``overlay`` on top: mappings merge key by key, anything else replaces."""
    out = dict(base)
    for key, value in overlay.items():
        if isinstance(value, ReplacingSection):
            out[key] = dict(value)
        elif isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _overlay(out[key], value)
        else:
            out[key] = value
    return out


class DuplicateKeyError(yaml.YAMLError):
    """A mapping names the same key twice (YAML says keys are unique; PyYAML silently keeps the last)."""


class _UniqueKeySafeLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` (no object construction) that refuses duplicate keys in any mapping."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            first_line: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue  # `<<: *anchor` merges are meant to be overridden
                key = self.construct_object(key_node, deep=True)
                line = key_node.start_mark.line + 1
                try:
                    if key in first_line:
                        raise DuplicateKeyError(f"duplicate key '{key}' at lines {first_line[key]} and {line} "
                                                "(the first one's values would be lost)")
                    first_line[key] = line
                except TypeError:
                    continue  # an unhashable key: SafeLoader reports it below
        return super().construct_mapping(node, deep=deep)


def _construct_replacing(loader: _UniqueKeySafeLoader, node) -> ReplacingSection:
    if not isinstance(node, yaml.MappingNode):
        raise yaml.constructor.ConstructorError(None, None, f"{REPLACE_TAG} tags a mapping, not a "
                                                f"{node.id}", node.start_mark)
    return ReplacingSection(loader.construct_mapping(node, deep=True))


_UniqueKeySafeLoader.add_constructor(REPLACE_TAG, _construct_replacing)


def safe_load_unique(text: str) -> Any:
    """``yaml.safe_load`` raising :class:`DuplicateKeyError` (with both line numbers) on a repeated key."""
    return yaml.load(text, Loader=_UniqueKeySafeLoader)  # a SafeLoader subclass: no object construction


def load_config_dict(schema: type[T], data: dict[str, Any], source: str = "dict") -> T:
    """Build a ``schema`` instance from an already-parsed mapping (e.g. a checkpoint's JSON config)."""
    return _build(schema, data, prefix="", source=source)


def _parse_override(item: str) -> tuple[str, Any]:
    if "=" not in item:
        raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. ppo.lr=1e-5")
    key, raw = item.split("=", 1)
    try:
        value = safe_load_unique(raw) if raw.strip() else ""
    except DuplicateKeyError as err:
        raise ConfigError(f"--set {item!r}: {err}") from None
    except yaml.YAMLError:
        value = raw
    return key.strip(), value


def _merge_override(schema: type, data: dict, parts: list[str], value: Any, full_key: str) -> None:
    """Check ``parts`` names a field of ``schema`` and its value's type and range, then write it into ``data``."""
    fields = {f.name: f for f in dataclasses.fields(schema)}
    head = parts[0]
    done = full_key[: len(full_key) - len(".".join(parts))].rstrip(".")
    here = f"{done}.{head}" if done else head
    if head not in fields:
        raise ConfigError(f"--set: unknown key '{here}' (known: {', '.join(sorted(fields))})")
    hint = _hints(schema)[head]
    if len(parts) == 1:
        checked = _coerce(hint, value, fields[head], key=here, source="--set")
        # a whole section replaces the file's section; _build overlays it onto the field's default instance
        data[head] = value if dataclasses.is_dataclass(checked) else checked
        return
    hint = _optional_section(hint)
    if not dataclasses.is_dataclass(hint):
        raise ConfigError(f"--set: key '{here}' is a value, not a section, so '{full_key}' does not exist")
    if data.get(head) is None:  # absent, or an optional section the file left null: its keys start from defaults
        data[head] = {}
    section = data[head]
    if not isinstance(section, dict):
        raise ConfigError(f"--set: key '{here}' must be a mapping, got {section!r}")
    _merge_override(hint, section, parts[1:], value, full_key)


def _optional_section(hint: Any) -> Any:
    """``Section | None`` → ``Section`` (a dotted override sets a key of it); any other hint unchanged."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        sections = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(sections) == 1 and dataclasses.is_dataclass(sections[0]):
            return sections[0]
    return hint


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _default_instance(field: dataclasses.Field) -> Any:
    """A field's default value (a fresh one from its factory), or None when it has none."""
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return None if field.default is dataclasses.MISSING else field.default


def _build(schema: type[T], data: Any, prefix: str, source: str, base: Any = None) -> T:
    """A ``schema`` instance from the mapping ``data``: given keys are checked and set, the others come from
    ``base`` (an instance of ``schema``) when given, else from the schema's defaults. A nested section is
    overlaid onto that field's default instance (``base``'s value, or the field's default), so a preset can be
    an instance such as ``field(default_factory=lambda: Split(episodes=64))`` and a YAML file or ``--set`` that
    gives one of its keys keeps the others."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: key '{prefix.rstrip('.')}' must be a mapping, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(schema)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{source}: unknown key '{prefix}{unknown[0]}' (known: {', '.join(sorted(fields))})")
    hints = _hints(schema)
    kwargs = {}
    for name, field in fields.items():
        if name not in data:
            continue
        hint = hints[name]
        if dataclasses.is_dataclass(hint):
            default = getattr(base, name) if base is not None else _default_instance(field)
            kwargs[name] = _build(hint, data[name] or {}, prefix=f"{prefix}{name}.", source=source,
                                  base=default if isinstance(default, hint) else None)
        else:
            kwargs[name] = _coerce(hint, data[name], field, key=f"{prefix}{name}", source=source)
    given = set(kwargs)
    if base is not None:
        kwargs = {**{f.name: getattr(base, f.name) for f in fields.values() if f.init}, **kwargs}
    try:
        instance = schema(**kwargs)
    except TypeError as err:  # a required field without a default
        raise ConfigError(f"{source}: {err}") from None
    # defaults are checked too: a schema whose default breaks its own bounds is a bug worth seeing at once
    for name, field in fields.items():
        if name not in given and not dataclasses.is_dataclass(hints[name]):
            _check_bounds(getattr(instance, name), field, key=f"{prefix}{name}", source="defaults")
    return instance


def _coerce(hint: Any, value: Any, field: dataclasses.Field, key: str, source: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        non_none = [a for a in args if a is not type(None)]
        errors = []
        for arg in non_none:
            try:
                return _coerce(arg, value, field, key, source)
            except ConfigError as err:
                errors.append(err)
        raise errors[0]
    if dataclasses.is_dataclass(hint):
        return _build(hint, value, prefix=f"{key}.", source=source)
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{source}: key '{key}' expects a list, got {value!r}")
        item_type = args[0] if args else Any
        items = [_coerce(item_type, v, _NO_BOUNDS, f"{key}[{i}]", source) for i, v in enumerate(value)]
        out = list(items) if origin is list else tuple(items)
        _check_bounds(out, field, key, source)
        return out
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{source}: key '{key}' expects a mapping, got {value!r}")
        vtype = args[1] if len(args) == 2 else Any
        out = {str(k): _coerce(vtype, v, _NO_BOUNDS, f"{key}.{k}", source) for k, v in value.items()}
        _check_bounds(out, field, key, source)
        return out
    if hint is Any:
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: key '{key}' expects true/false, got {value!r}")
    elif hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{source}: key '{key}' expects an integer, got {value!r}")
    elif hint is float:
        if isinstance(value, str):
            value = _yaml11_float(value)  # PyYAML reads `1e-5` (no dot) as a string
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{source}: key '{key}' expects a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{source}: key '{key}' must be finite, got {value!r}")
    elif hint is str and not isinstance(value, str):
        raise ConfigError(f"{source}: key '{key}' expects a string, got {value!r}")
    _check_bounds(value, field, key, source)
    return value


def _yaml11_float(text: str) -> float | str:
    try:
        return float(text)
    except ValueError:
        return text


def _check_bounds(value: Any, field: dataclasses.Field, key: str, source: str) -> None:
    meta = field.metadata
    choices, low, high = meta.get("choices"), meta.get("low"), meta.get("high")
    values = value if isinstance(value, (list, tuple)) else list(value.values()) if isinstance(value, dict) \
        else [value]
    for v in values:
        if choices is not None and v not in choices:
            raise ConfigError(f"{source}: key '{key}' = {v!r} is not one of {', '.join(map(str, choices))}")
        numeric = isinstance(v, (int, float)) and not isinstance(v, bool)
        if numeric and ((low is not None and v < low) or (high is not None and v > high)):
            lo = "-inf" if low is None else low
            hi = "inf" if high is None else high
            raise ConfigError(f"{source}: key '{key}' = {v!r} is out of range [{lo}, {hi}]")


_NO_BOUNDS = dataclasses.field(metadata={})


def to_dict(config: Any) -> dict[str, Any]:
    """A plain dict (YAML/JSON-safe) of a config dataclass."""
    return dataclasses.asdict(config)


def save_config(config: Any, path: str | Path) -> Path:
    """Write the resolved config as YAML (what the run actually used)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(to_dict(config), sort_keys=False))
    return path


def describe(schema: type) -> list[tuple[str, str, Any, str]]:
    """(dotted key, type, default, doc) for every leaf of ``schema``: the config reference."""
    rows = []
    instance = schema()
    hints = _hints(schema)

    def walk(cls: type, obj: Any, prefix: str) -> None:
        h = _hints(cls)
        for f in dataclasses.fields(cls):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(h[f.name]):
                walk(h[f.name], value, f"{prefix}{f.name}.")
            else:
                t = getattr(h[f.name], "__name__", str(h[f.name]))
                rng = ""
                if f.metadata.get("low") is not None or f.metadata.get("high") is not None:
                    rng = f" [{f.metadata.get('low')}, {f.metadata.get('high')}]"
                if f.metadata.get("choices"):
                    rng = f" one of {list(f.metadata['choices'])}"
                rows.append((prefix + f.name, t, value, (f.metadata.get("doc", "") + rng).strip()))

    del hints
    walk(schema, instance, "")
    return rows
