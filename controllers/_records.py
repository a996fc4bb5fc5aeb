"""Fast construction of the frozen, slotted output records on the 1 kHz path.

A frozen dataclass's generated ``__init__`` sets every field through
``object.__setattr__`` (about 0.2 us a field); a controller tick builds some 40 fields of
records. :func:`fast_constructor` returns a function that builds the same object (same
class, same field values, still frozen) by calling the slots' descriptors directly, about
twice as fast. Only for records without ``__post_init__``, defaults or validation.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")


def fast_constructor(cls: type[T]) -> Callable[..., T]:
    """A positional constructor of the slotted dataclass ``cls`` that skips ``__init__``."""
    if not dataclasses.is_dataclass(cls) or "__slots__" not in cls.__dict__:
        raise TypeError(f"{cls.__name__} is not a slotted dataclass")
    if hasattr(cls, "__post_init__"):
        raise TypeError(f"{cls.__name__} has a __post_init__; use its constructor")
    names = [f.name for f in dataclasses.fields(cls)]
    ns: dict[str, Any] = {"_new": object.__new__, "_cls": cls}
    for name in names:
        ns[f"_set_{name}"] = cls.__dict__[name].__set__  # the slot's member descriptor
    body = "".join(f"    _set_{name}(obj, {name})\n" for name in names)
    src = f"def make({', '.join(names)}):\n    obj = _new(_cls)\n{body}    return obj\n"
    exec(src, ns)  # generated from the field names only, as dataclasses itself does
    make = ns["make"]
    make.__doc__ = f"Build a {cls.__name__} (positional, in field order) without __init__."
    make.__qualname__ = f"fast_{cls.__name__}"
    return make

