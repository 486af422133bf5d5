"""Checks that a byte string is exactly one ROS 1 serialized message of a type, without
building the message: the field layout of the genpy class is walked, lengths and counts
are checked against the bytes present, and the body must end where the message ends.

genpy's own deserialize does not do this (a string or array whose length points past the
end is silently cut short, trailing bytes are ignored), and building a 10 MB mesh as
Python objects costs seconds; here an array of fixed-size elements (mesh vertices and
triangles, float64[] ...) is one multiplication, so checking is cheap for any size.
"""
import importlib
import struct
import threading

_U32 = struct.Struct("<I")
PRIMITIVES = {"bool": 1, "int8": 1, "uint8": 1, "byte": 1, "char": 1, "int16": 2, "uint16": 2,
              "int32": 4, "uint32": 4, "int64": 8, "uint64": 8, "float32": 4, "float64": 8,
              "time": 8, "duration": 8}


class WireError(ValueError):
    """The bytes are not a message of the type; the text names the field."""


class _Field:
    __slots__ = ("name", "base", "array", "length", "size", "spec")

    def __init__(self, name, base, array, length):
        self.name, self.base, self.array, self.length = name, base, array, length
        self.size = PRIMITIVES.get(base)       # bytes of one primitive element, else None
        self.spec = None                       # _Spec of a nested message


class _Spec:
    __slots__ = ("type", "fields", "fixed", "minimum")


_specs = {}
_lock = threading.Lock()


def _nested_class(type_name):
    if type_name == "Header":
        type_name = "std_msgs/Header"
    package, _, name = type_name.partition("/")
    return getattr(importlib.import_module(package + ".msg"), name)


def _spec(cls):
    with _lock:
        spec = _specs.get(cls)
    if spec is not None:
        return spec
    spec = _Spec()
    spec.type = getattr(cls, "_type", cls.__name__)
    spec.fields = []
    fixed, minimum = 0, 0
    for name, slot_type in zip(cls.__slots__, cls._slot_types):
        base, array, length = slot_type, False, None
        if slot_type.endswith("]"):
            base, _, dim = slot_type[:-1].partition("[")
            array = True
            length = int(dim) if dim else None
        f = _Field(name, base, array, length)
        if f.size is None and base != "string":
            f.spec = _spec(_nested_class(base))
        elem_fixed = f.size if f.size is not None else (f.spec.fixed if f.spec else None)
        elem_min = f.size if f.size is not None else (f.spec.minimum if f.spec else 4)
        if not array:
            field_fixed, field_min = elem_fixed, elem_min
        elif length is not None:
            field_fixed = elem_fixed * length if elem_fixed is not None else None
            field_min = elem_min * length
        else:
            field_fixed, field_min = None, 4
        fixed = fixed + field_fixed if (fixed is not None and field_fixed is not None) else None
        minimum += field_min
        spec.fields.append(f)
    spec.fixed, spec.minimum = fixed, minimum
    with _lock:
        _specs[cls] = spec
    return spec


def _need(buf, off, n, path):
    if off + n > len(buf):
        raise WireError(f"{path}: needs {n} more bytes at offset {off}, the body has {len(buf)}")


def _count(buf, off, path):
    _need(buf, off, 4, path)
    return _U32.unpack_from(buf, off)[0], off + 4


def _element(f, buf, off, path):
    if f.size is not None:
        _need(buf, off, f.size, path)
        return off + f.size
    if f.spec is None:                          # string
        n, off = _count(buf, off, path)
        _need(buf, off, n, path)
        return off + n
    return _walk(f.spec, buf, off, path)


def _walk(spec, buf, off, path):
    if spec.fixed is not None:
        _need(buf, off, spec.fixed, path or spec.type)
        return off + spec.fixed
    for f in spec.fields:
        where = f"{path}.{f.name}" if path else f.name
        if not f.array:
            off = _element(f, buf, off, where)
            continue
        if f.length is None:
            count, off = _count(buf, off, where)
        else:
            count = f.length
        elem_fixed = f.size if f.size is not None else (f.spec.fixed if f.spec else None)
        if elem_fixed is not None:
            _need(buf, off, count * elem_fixed, f"{where}[{count}]")
            off += count * elem_fixed
            continue
        elem_min = f.spec.minimum if f.spec else 4
        _need(buf, off, count * elem_min, f"{where}[{count}]")
        for i in range(count):
            off = _element(f, buf, off, f"{where}[{i}]")
    return off


def check(cls, data):
    """Raise WireError unless data is exactly one serialized message of genpy class cls."""
    spec = _spec(cls)
    end = _walk(spec, data, 0, "")
    if end != len(data):
        raise WireError(f"{len(data) - end} bytes after the end of the message ({end} of {len(data)} used)")


def fixed_size(cls):
    """Serialized size of cls when it has no variable-length part, else None."""
    return _spec(cls).fixed
