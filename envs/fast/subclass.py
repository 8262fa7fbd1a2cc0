"""Derive "fast" subclasses that swap in faster, bit-identical versions of stock highway-env methods.

A replacement is installed only where the class still inherits the stock implementation, so anything a user
subclass customised keeps running exactly as written. The generated class comes first in the MRO (it subclasses
the original), which is what lets an instance opt in by assigning ``obj.__class__``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable

Replacement = tuple
"""(stock class that defines the method, method name, faster function with the same contract[, predicate]).

The optional predicate ``(cls) -> bool`` states further conditions, e.g. that a helper it relies on is stock too.
"""

_derived: dict[type, type] = {}
_derived_names: set[str] = set()


def is_fast_subclass(cls: type) -> bool:
    """Whether ``cls`` was produced by :func:`derive_fast_subclass`."""
    return cls in _derived.values()


def derive_fast_subclass(
    cls: type,
    replacements: Iterable[Replacement],
    helpers: dict[str, Callable] | None = None,
    module: str = __name__,
) -> type:
    """Return (and cache) ``Fast<Name>``, a subclass of ``cls`` using the replacements it is eligible for.

    :param cls: the class to accelerate (returned unchanged if it is already a derived fast class).
    :param replacements: candidate substitutions; each applies only if ``cls.<name> is <stock class>.<name>``.
        Replacement functions must not use zero-argument ``super()``: they are re-homed into new classes.
    :param helpers: extra attributes every derived class gets (private helpers the replacements call).
    :param module: module the derived class claims to live in; it is also registered there by name so that
        ``highway_env.utils.class_from_path(get_class_path(type(obj)))`` round-trips within a process.
    """
    if is_fast_subclass(cls):
        return cls
    if cls in _derived:
        return _derived[cls]
    namespace: dict[str, object] = dict(helpers or {})
    for stock_owner, name, fast_function, *predicate in replacements:
        if getattr(cls, name, None) is getattr(stock_owner, name) and all(check(cls) for check in predicate):
            namespace[name] = fast_function
    name = _unique_name(f"Fast{cls.__name__}")
    namespace.update(
        __module__=module,
        __qualname__=name,
        __doc__=f"{cls.__qualname__} with bit-identical fast helpers ({', '.join(sorted(namespace)) or 'none'}).",
    )
    # type(cls) keeps custom metaclasses (RoadObject is an ABC).
    fast_cls = type(cls)(name, (cls,), namespace)
    _derived[cls] = fast_cls
    setattr(sys.modules[module], name, fast_cls)
    return fast_cls


def _unique_name(name: str) -> str:
    """Two user classes may share a name (different modules); their fast twins must not."""
    candidate, suffix = name, 2
    while candidate in _derived_names:
        candidate, suffix = f"{name}{suffix}", suffix + 1
    _derived_names.add(candidate)
    return candidate


def inherited_after(cls: type, owner: type, name: str):
    """What ``super(owner, self).<name>`` finds for instances of ``cls`` (None if nothing)."""
    mro = cls.__mro__
    for base in mro[mro.index(owner) + 1 :]:
        if name in base.__dict__:
            return base.__dict__[name]
    return None
