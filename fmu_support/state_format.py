"""The data-only format of an FMU state: bytes that are read as numbers, text and arrays, never as code.

A state file is a header and one value tree::

    magic    b"TAFF-FMU-STATE\\0"          15 bytes
    version  u16 (little-endian)          FORMAT_VERSION
    unit     string                       the unit's name ("orbit", "gnss", "taff")
    digest   string                       sha256 of the unit's interface and state declaration
    value    the tree {"variables": {...}, "internal": {...}}

Every value starts with a one-byte tag: ``N`` None, ``T``/``F`` booleans, ``f`` a float64,
``i`` an integer (u8 length, then two's complement little-endian: the 128-bit words of a PCG64
generator fit), ``s`` a string (u32 length, UTF-8), ``a`` a numpy array (dtype as text, one of
:data:`ARRAY_DTYPES`, u8 ndim, ndim u64 dimensions, the raw little-endian C-order buffer),
``l`` a list (u32 count, values) and ``d`` a dict (u32 count, then string key and value each).
Lengths are u32 little-endian.  Decoding builds only those types; any byte out of place (a
truncation, a tag or dtype not listed, a length past the end, bytes left over, nesting deeper
than :data:`MAX_DEPTH`) stops it with a :class:`StateRefused` naming the offset.

Beside its interface each unit declares what its state holds, as a tree of specs
(:class:`Float`, :class:`Int`, :class:`Bool`, :class:`Str`, :class:`Array`, :class:`Nullable`,
:class:`Tuple`, :class:`Seq`, :class:`SetOf`, :class:`Keys`, :class:`DictOf`, :class:`EnumOf`,
:class:`Rng`, :class:`Record`, :class:`Attrs`, :class:`ByClass`).  The same declaration writes the
state (``dump``: a live value that does not fit it is a programming error, :class:`StateError`),
checks a decoded tree (``check``: every field's name, type, dtype and shape, or
:class:`StateRefused` naming the field's path) and rebuilds the live values (``restore``: a
:class:`Record` is made with the declared class and fields; an :class:`Attrs` object is one the
unit built from its parameters, given back its evolving attributes).  An object whose attributes
are not exactly the declared ones (state plus ``fixed``) cannot be written: state and loader cannot
drift apart unnoticed.

Standard library and numpy only (bundled into every FMU with :mod:`fmu_support`).
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import struct
from typing import Any, Iterable, Mapping

import numpy as np

MAGIC = b"TAFF-FMU-STATE\0"
FORMAT_VERSION = 1
ARRAY_DTYPES = ("<f8", "<i8", "|b1")
"""The dtypes an array of a state may have (float64, int64, bool)."""
MAX_DEPTH = 32
"""Deepest nesting of lists and dicts a state may have (the declarations need 8)."""

_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_F64 = struct.Struct("<d")


class StateError(TypeError):
    """A live value does not fit its declaration (a programming error: the state cannot be written)."""


class StateRefused(ValueError):
    """Bytes or a decoded tree that are not a state of this unit: what is wrong and where."""


# ------------------------------------------------------------------ the value tree <-> bytes
def _encode(value: Any, out: list) -> None:
    kind = type(value)
    if value is None:
        out.append(b"N")
    elif kind is bool:
        out.append(b"T" if value else b"F")
    elif kind is float:
        out.append(b"f" + _F64.pack(value))
    elif kind is int:
        raw = value.to_bytes((value.bit_length() + 8) // 8, "little", signed=True)
        out.append(b"i" + bytes((len(raw),)) + raw)
    elif kind is str:
        raw = value.encode("utf-8")
        out.append(b"s" + _U32.pack(len(raw)) + raw)
    elif kind is np.ndarray:
        dtype = value.dtype.str
        if dtype not in ARRAY_DTYPES:
            raise StateError(f"array dtype {dtype} is not one of {ARRAY_DTYPES}")
        head = dtype.encode()
        out.append(b"a" + bytes((len(head),)) + head + bytes((value.ndim,)) + b"".join(_U64.pack(n) for n in value.shape))
        out.append(np.ascontiguousarray(value).tobytes())
    elif kind is list:
        out.append(b"l" + _U32.pack(len(value)))
        for item in value:
            _encode(item, out)
    elif kind is dict:
        out.append(b"d" + _U32.pack(len(value)))
        for key, item in value.items():
            _encode(key, out)
            _encode(item, out)
    else:
        raise StateError(f"{kind.__name__} is not a state value type")


class _Reader:
    """Reads one value tree from ``data``, refusing anything out of place."""

    def __init__(self, data: bytes, offset: int = 0):
        self.data = memoryview(data)
        self.pos = offset

    def take(self, n: int) -> memoryview:
        end = self.pos + n
        if n < 0 or end > len(self.data):
            raise StateRefused(f"truncated: {n} bytes wanted at byte {self.pos}, {len(self.data) - self.pos} left")
        chunk = self.data[self.pos:end]
        self.pos = end
        return chunk

    def u8(self) -> int:
        return self.take(1)[0]

    def u32(self) -> int:
        return _U32.unpack(self.take(4))[0]

    def text(self) -> str:
        at = self.pos
        try:
            return str(self.take(self.u32()), "utf-8")
        except UnicodeDecodeError:
            raise StateRefused(f"string at byte {at} is not UTF-8") from None

    def value(self, depth: int = 0) -> Any:
        if depth > MAX_DEPTH:
            raise StateRefused(f"nested deeper than {MAX_DEPTH} at byte {self.pos}")
        at = self.pos
        tag = bytes(self.take(1))
        if tag == b"N":
            return None
        if tag in (b"T", b"F"):
            return tag == b"T"
        if tag == b"f":
            return _F64.unpack(self.take(8))[0]
        if tag == b"i":
            return int.from_bytes(self.take(self.u8()), "little", signed=True)
        if tag == b"s":
            return self.text()
        if tag == b"a":
            return self.array(at)
        if tag == b"l":
            return [self.value(depth + 1) for _ in range(self.count(at))]
        if tag == b"d":
            items = {}
            for _ in range(self.count(at)):
                key = self.value(depth + 1)
                if type(key) is not str:
                    raise StateRefused(f"dict key at byte {at} is {type(key).__name__}, not a string")
                items[key] = self.value(depth + 1)
            return items
        raise StateRefused(f"unknown value tag {tag!r} at byte {at}")

    def count(self, at: int) -> int:
        n = self.u32()
        if n > len(self.data) - self.pos:  # every item takes at least one byte
            raise StateRefused(f"count {n} at byte {at} exceeds the {len(self.data) - self.pos} bytes left")
        return n

    def array(self, at: int) -> np.ndarray:
        dtype = str(self.take(self.u8()), "ascii", "replace")
        if dtype not in ARRAY_DTYPES:
            raise StateRefused(f"array dtype {dtype!r} at byte {at} is not one of {ARRAY_DTYPES}")
        shape = tuple(_U64.unpack(self.take(8))[0] for _ in range(self.u8()))
        size = 1
        for n in shape:
            size *= n
        raw = self.take(size * np.dtype(dtype).itemsize)
        return np.frombuffer(raw, dtype=dtype).reshape(shape).copy()


def encode_tree(value: Any) -> bytes:
    """The bytes of a value tree (None, bool, float, int, str, numpy arrays, lists, dicts with string keys)."""
    out: list = []
    _encode(value, out)
    return b"".join(out)


def decode_tree(data: bytes, offset: int = 0) -> Any:
    """The value tree of :func:`encode_tree`'s bytes from ``offset``: all of them, or :class:`StateRefused`."""
    reader = _Reader(data, offset)
    value = reader.value()
    if reader.pos != len(reader.data):
        raise StateRefused(f"{len(reader.data) - reader.pos} bytes left over after the state (byte {reader.pos})")
    return value


# ------------------------------------------------------------------ the declarations
class Spec:
    """What one field of a state holds: ``dump`` a live value to a tree, ``check`` a decoded tree,
    ``restore`` the live value from a checked tree (``live``: the value the unit built, or None)."""

    def dump(self, value: Any, path: str) -> Any:  # pragma: no cover - every spec implements it
        raise NotImplementedError

    def check(self, tree: Any, path: str) -> None:  # pragma: no cover - every spec implements it
        raise NotImplementedError

    def restore(self, live: Any, tree: Any, path: str) -> Any:
        return tree

    def describe(self) -> str:  # pragma: no cover - every spec implements it
        raise NotImplementedError


def _kind(tree: Any) -> str:
    return "an array" if isinstance(tree, np.ndarray) else type(tree).__name__


def _expect(tree: Any, kind: type, path: str, what: str) -> None:
    if type(tree) is not kind:
        raise StateRefused(f"field {path!r} holds {_kind(tree)}, declared {what}")


class _Scalar(Spec):
    name = ""
    kind: type = object
    accepts: tuple[type, ...] = ()

    def dump(self, value, path):
        if not isinstance(value, self.accepts):
            raise StateError(f"{path}: {type(value).__name__} is not a {self.name}")
        return self.kind(value)

    def check(self, tree, path):
        _expect(tree, self.kind, path, self.name)

    def describe(self):
        return self.name


class Float(_Scalar):
    name, kind, accepts = "float", float, (float, int, np.floating, np.integer)


class Int(_Scalar):
    name, kind, accepts = "int", int, (int, np.integer)

    def dump(self, value, path):
        if isinstance(value, (bool, np.bool_)):
            raise StateError(f"{path}: a bool is not an int")
        return super().dump(value, path)


class Bool(_Scalar):
    name, kind, accepts = "bool", bool, (bool, np.bool_, int, np.integer)


class Str(_Scalar):
    name, kind, accepts = "str", str, (str,)


FLOAT, INT, BOOL, STR = Float(), Int(), Bool(), Str()


class Array(Spec):
    """A numpy array of ``dtype`` (one of :data:`ARRAY_DTYPES`) and ``shape`` (None: any length there)."""

    def __init__(self, dtype: str, shape: tuple[int | None, ...]):
        self.dtype, self.shape = np.dtype(dtype).str, tuple(shape)

    def _fits(self, shape) -> bool:
        return len(shape) == len(self.shape) and all(d is None or d == n for d, n in zip(self.shape, shape))

    def dump(self, value, path):
        if not isinstance(value, np.ndarray) or value.dtype.str != self.dtype or not self._fits(value.shape):
            got = f"{value.dtype.str} {value.shape}" if isinstance(value, np.ndarray) else type(value).__name__
            raise StateError(f"{path}: {got} is not an array {self.describe()}")
        return np.array(value, dtype=self.dtype, copy=True)

    def check(self, tree, path):
        if not isinstance(tree, np.ndarray):
            raise StateRefused(f"field {path!r} holds {_kind(tree)}, declared an array {self.describe()}")
        if tree.dtype.str != self.dtype or not self._fits(tree.shape):
            raise StateRefused(f"field {path!r} is an array {tree.dtype.str} of shape {tree.shape}, declared {self.describe()}")

    def restore(self, live, tree, path):
        return tree.copy()

    def describe(self):
        return f"{self.dtype}{list(self.shape)}"


def f8(*shape: int | None) -> Array:
    """A float64 array of ``shape``."""
    return Array("<f8", shape)


class Nullable(Spec):
    """None or a value of ``inner``."""

    def __init__(self, inner: Spec):
        self.inner = inner

    def dump(self, value, path):
        return None if value is None else self.inner.dump(value, path)

    def check(self, tree, path):
        if tree is not None:
            self.inner.check(tree, path)

    def restore(self, live, tree, path):
        return None if tree is None else self.inner.restore(live, tree, path)

    def describe(self):
        return f"{self.inner.describe()}?"


class Tuple(Spec):
    """A fixed-length tuple, one spec per item (written as a list)."""

    def __init__(self, *items: Spec):
        self.items = items

    def dump(self, value, path):
        if not isinstance(value, (tuple, list)) or len(value) != len(self.items):
            raise StateError(f"{path}: {type(value).__name__} is not a {len(self.items)}-tuple")
        return [s.dump(v, f"{path}[{i}]") for i, (s, v) in enumerate(zip(self.items, value))]

    def check(self, tree, path):
        _expect(tree, list, path, f"a {len(self.items)}-tuple")
        if len(tree) != len(self.items):
            raise StateRefused(f"field {path!r} has {len(tree)} items, declared {len(self.items)}")
        for i, (s, t) in enumerate(zip(self.items, tree)):
            s.check(t, f"{path}[{i}]")

    def restore(self, live, tree, path):
        lives = live if isinstance(live, tuple) and len(live) == len(tree) else (None,) * len(tree)
        return tuple(s.restore(v, t, f"{path}[{i}]") for i, (s, v, t) in enumerate(zip(self.items, lives, tree)))

    def describe(self):
        return "(" + ", ".join(s.describe() for s in self.items) + ")"


def floats(n: int) -> Tuple:
    """A tuple of ``n`` floats."""
    return Tuple(*(FLOAT,) * n)


class Seq(Spec):
    """A list (or, ``as_tuple``, a tuple) of any length, every item of ``item``."""

    def __init__(self, item: Spec, *, as_tuple: bool = False):
        self.item, self.as_tuple = item, as_tuple

    def dump(self, value, path):
        if not isinstance(value, tuple if self.as_tuple else list):
            raise StateError(f"{path}: {type(value).__name__} is not a {'tuple' if self.as_tuple else 'list'}")
        return [self.item.dump(v, f"{path}[{i}]") for i, v in enumerate(value)]

    def check(self, tree, path):
        _expect(tree, list, path, "a sequence")
        for i, t in enumerate(tree):
            self.item.check(t, f"{path}[{i}]")

    def restore(self, live, tree, path):
        lives = live if isinstance(live, (list, tuple)) and len(live) == len(tree) else (None,) * len(tree)
        items = [self.item.restore(v, t, f"{path}[{i}]") for i, (v, t) in enumerate(zip(lives, tree))]
        return tuple(items) if self.as_tuple else items

    def describe(self):
        return f"{'tuple' if self.as_tuple else 'list'}[{self.item.describe()}]"


class SetOf(Spec):
    """A set, written as the sorted list of its items."""

    def __init__(self, item: Spec):
        self.item = item

    def dump(self, value, path):
        if not isinstance(value, set):
            raise StateError(f"{path}: {type(value).__name__} is not a set")
        return [self.item.dump(v, f"{path}{{}}") for v in sorted(value)]

    def check(self, tree, path):
        _expect(tree, list, path, "a set")
        for t in tree:
            self.item.check(t, f"{path}{{}}")

    def restore(self, live, tree, path):
        try:
            return {self.item.restore(None, t, path) for t in tree}
        except TypeError:  # an unhashable item
            raise StateRefused(f"field {path!r}: items of a set must be hashable") from None

    def describe(self):
        return f"set[{self.item.describe()}]"


class Keys(Spec):
    """A dict with exactly the declared keys (strings), one spec each."""

    def __init__(self, fields: Mapping[str, Spec]):
        self.fields = dict(fields)

    def dump(self, value, path):
        if not isinstance(value, Mapping) or set(value) != set(self.fields):
            raise StateError(f"{path}: keys {sorted(value) if isinstance(value, Mapping) else type(value).__name__}, declared {sorted(self.fields)}")
        return {k: s.dump(value[k], f"{path}.{k}") for k, s in self.fields.items()}

    def check(self, tree, path):
        _expect(tree, dict, path, "a dict")
        _same_names(tree, self.fields, path)
        for k, s in self.fields.items():
            s.check(tree[k], f"{path}.{k}")

    def restore(self, live, tree, path):
        lives = live if isinstance(live, dict) else {}
        restored = {k: s.restore(lives.get(k), tree[k], f"{path}.{k}") for k, s in self.fields.items()}
        if isinstance(live, dict):  # the unit's own dict, given back its values
            live.clear()
            live.update(restored)
            return live
        return restored

    def describe(self):
        return "{" + ", ".join(f"{k}: {s.describe()}" for k, s in self.fields.items()) + "}"


def _same_names(tree: Mapping, declared: Mapping, path: str) -> None:
    missing, extra = sorted(set(declared) - set(tree)), sorted(set(tree) - set(declared))
    if missing or extra:
        what = "; ".join(p for p in (f"missing {missing}" if missing else "", f"not declared {extra}" if extra else "") if p)
        raise StateRefused(f"field {path!r}: {what}")


class DictOf(Spec):
    """A dict of any keys of ``key`` (int, float or str), written as a list of [key, value] pairs."""

    def __init__(self, key: Spec, value: Spec):
        self.key, self.value = key, value

    def dump(self, value, path):
        if not isinstance(value, dict):
            raise StateError(f"{path}: {type(value).__name__} is not a dict")
        return [[self.key.dump(k, f"{path}<key>"), self.value.dump(v, f"{path}[{k!r}]")] for k, v in value.items()]

    def check(self, tree, path):
        _expect(tree, list, path, "a dict (list of pairs)")
        for pair in tree:
            if type(pair) is not list or len(pair) != 2:
                raise StateRefused(f"field {path!r}: an item is not a [key, value] pair")
            self.key.check(pair[0], f"{path}<key>")
            self.value.check(pair[1], f"{path}[{pair[0]!r}]")

    def restore(self, live, tree, path):
        return {k: self.value.restore(None, v, f"{path}[{k!r}]") for k, v in tree}

    def describe(self):
        return f"dict[{self.key.describe()}, {self.value.describe()}]"


class Named(Spec):
    """A dict of any string keys, every value of ``value``."""

    def __init__(self, value: Spec):
        self.value = value

    def dump(self, value, path):
        if not isinstance(value, Mapping) or not all(type(k) is str for k in value):
            raise StateError(f"{path}: {type(value).__name__} is not a dict with string keys")
        return {k: self.value.dump(v, f"{path}.{k}") for k, v in value.items()}

    def check(self, tree, path):
        _expect(tree, dict, path, "a dict")
        for k, t in tree.items():
            self.value.check(t, f"{path}.{k}")

    def restore(self, live, tree, path):
        return {k: self.value.restore(None, t, f"{path}.{k}") for k, t in tree.items()}

    def describe(self):
        return f"dict[str, {self.value.describe()}]"


class Number(Spec):
    """An int or a float, kept as the one it is (an FMI Integer or Boolean value as an int, a Real as a float)."""

    def dump(self, value, path):
        if isinstance(value, (bool, np.bool_)):
            return int(value)
        if isinstance(value, (int, np.integer)):
            return int(value)
        if isinstance(value, (float, np.floating)):
            return float(value)
        raise StateError(f"{path}: {type(value).__name__} is not a number")

    def check(self, tree, path):
        if type(tree) not in (int, float):
            raise StateRefused(f"field {path!r} holds {_kind(tree)}, declared a number")

    def describe(self):
        return "number"


NUMBER = Number()


class EnumOf(Spec):
    """A member of the enum ``cls``, written as its name."""

    def __init__(self, cls: type[enum.Enum]):
        self.cls = cls

    def dump(self, value, path):
        if not isinstance(value, self.cls):
            raise StateError(f"{path}: {value!r} is not a {self.cls.__name__}")
        return value.name

    def check(self, tree, path):
        _expect(tree, str, path, f"a {self.cls.__name__} name")
        if tree not in self.cls.__members__:
            raise StateRefused(f"field {path!r}: {tree!r} is not a {self.cls.__name__} ({', '.join(self.cls.__members__)})")

    def restore(self, live, tree, path):
        return self.cls[tree]

    def describe(self):
        return f"{self.cls.__name__}<{','.join(self.cls.__members__)}>"


_U128 = 1 << 128


class _Word(Int):
    """An integer in [0, 2**128)."""

    def check(self, tree, path):
        super().check(tree, path)
        if not 0 <= tree < _U128:
            raise StateRefused(f"field {path!r}: {tree} is not a 128-bit word")

    def describe(self):
        return "u128"


_PCG64_STATE = Keys({"bit_generator": STR, "state": Keys({"state": _Word(), "inc": _Word()}), "has_uint32": INT, "uinteger": _Word()})


class Rng(Spec):
    """A numpy ``Generator`` on PCG64, written as its ``bit_generator.state`` (plain integers and a name)."""

    def dump(self, value, path):
        if not isinstance(value, np.random.Generator) or not isinstance(value.bit_generator, np.random.PCG64):
            raise StateError(f"{path}: {type(value).__name__} is not a Generator on PCG64")
        return _PCG64_STATE.dump(value.bit_generator.state, path)

    def check(self, tree, path):
        _PCG64_STATE.check(tree, path)
        if tree["bit_generator"] != "PCG64" or tree["has_uint32"] not in (0, 1):
            raise StateRefused(f"field {path!r}: not the state of a PCG64 generator")

    def restore(self, live, tree, path):
        generator = live if isinstance(live, np.random.Generator) and isinstance(live.bit_generator, np.random.PCG64) \
            else np.random.Generator(np.random.PCG64(0))
        generator.bit_generator.state = {"bit_generator": "PCG64", "state": dict(tree["state"]),
                                         "has_uint32": tree["has_uint32"], "uinteger": tree["uinteger"]}
        return generator

    def describe(self):
        return "Generator<PCG64>"


RNG = Rng()


def _attributes(value: Any) -> dict[str, Any]:
    """The fields of a record or object: a named tuple's, a dataclass's, else its ``__dict__``."""
    if isinstance(value, tuple) and hasattr(value, "_fields"):
        return dict(zip(value._fields, value))
    if dataclasses.is_dataclass(value) and not hasattr(value, "__dict__"):
        return {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
    return vars(value)


class _Fields(Spec):
    """The shared part of :class:`Record` and :class:`Attrs`: declared attributes of one class."""

    def __init__(self, cls: type, fields: Mapping[str, Spec], fixed: Iterable[str] = ()):
        self.cls, self.fields, self.fixed = cls, dict(fields), tuple(fixed)

    def dump(self, value, path):
        if type(value) is not self.cls:
            raise StateError(f"{path}: {type(value).__name__} is not a {self.cls.__name__}")
        attrs = _attributes(value)
        declared = set(self.fields) | set(self.fixed)
        if set(attrs) != declared:
            raise StateError(f"{path}: {self.cls.__name__} has attributes {sorted(set(attrs) - declared)} not declared, "
                             f"lacks {sorted(declared - set(attrs))} (its state declaration is out of date)")
        return {k: s.dump(attrs[k], f"{path}.{k}") for k, s in self.fields.items()}

    def check(self, tree, path):
        _expect(tree, dict, path, f"a {self.cls.__name__}")
        _same_names(tree, self.fields, path)
        for k, s in self.fields.items():
            s.check(tree[k], f"{path}.{k}")

    def describe(self):
        body = ", ".join(f"{k}: {s.describe()}" for k, s in self.fields.items())
        return f"{self.cls.__name__}({body}; fixed {','.join(self.fixed)})"


class Record(_Fields):
    """A value object of class ``cls`` (dataclass, named tuple or plain class) made anew from its
    declared fields on restore: ``__new__`` and the fields set, no constructor runs."""

    def restore(self, live, tree, path):
        values = {k: s.restore(None, tree[k], f"{path}.{k}") for k, s in self.fields.items()}
        if issubclass(self.cls, tuple):
            return self.cls(**values)
        obj = self.cls.__new__(self.cls)
        for k, v in values.items():
            object.__setattr__(obj, k, v)
        return obj


class Attrs(_Fields):
    """An object the unit builds from its parameters (``live`` on restore), whose declared
    attributes are given back their values; the ``fixed`` ones (configuration) stay as built."""

    def restore(self, live, tree, path):
        if type(live) is not self.cls:
            raise StateRefused(f"field {path!r}: the unit built {type(live).__name__}, the state holds a {self.cls.__name__}")
        for k, s in self.fields.items():
            object.__setattr__(live, k, s.restore(getattr(live, k, None), tree[k], f"{path}.{k}"))
        return live


class ByClass(Spec):
    """One of several classes, each with its spec (an :class:`Attrs` or :class:`Record`), written as
    ``{"class": name, "fields": ...}``; on restore the class the unit built must be the state's."""

    def __init__(self, *specs: _Fields):
        self.specs = {s.cls.__name__: s for s in specs}

    def dump(self, value, path):
        spec = self.specs.get(type(value).__name__)
        if spec is None:
            raise StateError(f"{path}: {type(value).__name__} is not one of {sorted(self.specs)}")
        return {"class": type(value).__name__, "fields": spec.dump(value, path)}

    def check(self, tree, path):
        _expect(tree, dict, path, f"one of {sorted(self.specs)}")
        _same_names(tree, {"class": None, "fields": None}, path)
        spec = self.specs.get(tree["class"]) if type(tree["class"]) is str else None
        if spec is None:
            raise StateRefused(f"field {path!r}: class {tree['class']!r} is not one of {sorted(self.specs)}")
        spec.check(tree["fields"], path)

    def restore(self, live, tree, path):
        return self.specs[tree["class"]].restore(live, tree["fields"], path)

    def describe(self):
        return "|".join(s.describe() for s in self.specs.values())


def dataclass_fields(cls: type, *, fixed: Iterable[str] = (), **specs: Spec) -> dict[str, Spec]:
    """The specs of a dataclass's fields: those annotated ``float``, ``int``, ``bool`` or ``str``
    from their annotation, every other one (and only those) given in ``specs``; ``fixed`` ones left out."""
    simple = {"float": FLOAT, "int": INT, "bool": BOOL, "str": STR}
    fixed = tuple(fixed)
    out: dict[str, Spec] = {}
    for f in dataclasses.fields(cls):
        if f.name in fixed:
            continue
        spec = specs.pop(f.name, None) or simple.get(f.type if isinstance(f.type, str) else getattr(f.type, "__name__", ""))
        if spec is None:
            raise TypeError(f"{cls.__name__}.{f.name} ({f.type}): declare its spec")
        out[f.name] = spec
    if specs:
        raise TypeError(f"{cls.__name__} has no fields {sorted(specs)}")
    return out


# ------------------------------------------------------------------ a unit's state: header and tree
@dataclasses.dataclass(frozen=True)
class StateLayout:
    """What one unit's FMU state holds: its registered variables (by the interface's types) and
    its internal state (one spec per slave attribute), behind the header."""

    unit: str
    variables: Keys
    internal: Keys

    @property
    def digest(self) -> str:
        """sha256 of the unit's name, variables and internal declaration: another interface or
        another declaration, another digest."""
        text = f"{self.unit}\n{self.variables.describe()}\n{self.internal.describe()}"
        return hashlib.sha256(text.encode()).hexdigest()

    def header(self) -> bytes:
        return MAGIC + _U16.pack(FORMAT_VERSION) + encode_tree(self.unit) + encode_tree(self.digest)

    def encode(self, variables: Mapping[str, Any], internal: Mapping[str, Any]) -> bytes:
        """The state file of these values (:class:`StateError` when one does not fit its declaration)."""
        tree = {"variables": self.variables.dump(variables, "variables"), "internal": self.internal.dump(internal, "internal")}
        return self.header() + encode_tree(tree)

    def decode(self, data: bytes) -> dict[str, Any]:
        """The checked tree of a state file of this unit, or :class:`StateRefused` saying what is wrong."""
        data = bytes(data)
        if not data.startswith(MAGIC):
            raise StateRefused(f"not an FMU state of the {self.unit} unit: the first bytes are {data[:len(MAGIC)]!r}, not the state format's")
        reader = _Reader(data, len(MAGIC))
        version = _U16.unpack(reader.take(2))[0]
        if version != FORMAT_VERSION:
            raise StateRefused(f"state format version {version}, this FMU reads version {FORMAT_VERSION}")
        unit, digest = reader.value(), reader.value()
        if unit != self.unit:
            raise StateRefused(f"a state of unit {unit!r}, this is {self.unit!r}")
        if digest != self.digest:
            raise StateRefused(f"a state of another {self.unit} interface or state declaration (digest {str(digest)[:12]}, this FMU's {self.digest[:12]})")
        tree = decode_tree(data, reader.pos)
        _expect(tree, dict, "", "the state")
        _same_names(tree, {"variables": None, "internal": None}, "")
        self.variables.check(tree["variables"], "variables")
        self.internal.check(tree["internal"], "internal")
        return tree


def interface_variables(interface: Iterable[Any], *, types: Mapping[str, Spec]) -> Keys:
    """The :class:`Keys` of a unit's registered variables, each by its FMI type (``types``: type -> spec)."""
    return Keys({v.name: types[v.type] for v in interface})


__all__ = ["ARRAY_DTYPES", "Array", "Attrs", "BOOL", "ByClass", "DictOf", "EnumOf", "FLOAT", "FORMAT_VERSION", "INT", "Keys",
           "MAGIC", "NUMBER", "Named", "Nullable", "RNG", "Record", "STR", "Seq", "SetOf", "Spec", "StateError", "StateLayout", "StateRefused",
           "Tuple", "dataclass_fields", "decode_tree", "encode_tree", "f8", "floats", "interface_variables"]
