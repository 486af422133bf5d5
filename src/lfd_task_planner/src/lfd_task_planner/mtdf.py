"""MTDF (manipulation task description format) parsing and validation, versions 1 and 2
(version 2: rule descriptors, and the keyframe kinds trajectory, articulate, insert and
release besides pick and place; a version 1 document reads as before).

Every problem is reported, each naming the keyframe index, the field and the YAML line,
so a recorder author can fix the file in one pass. docs/mtdf.md is the format's spec.

The reader cannot be made to crash or hang by its input: the text is read as a stream of
YAML events (libyaml's parser when PyYAML has it, PyYAML's own otherwise; both iterative)
and the document's values are built from that stream here, without recursion, with the
limits below checked as each event arrives, before any value is constructed or shown.
Scalars are resolved and constructed by PyYAML's SafeLoader rules (its resolver and its
SafeConstructor's scalar constructors), so an accepted document reads exactly as
`yaml.safe_load` reads it. Every message is bounded, and values in it are shortened.
"""
import math
import re
from dataclasses import dataclass, field

import numpy as np
import yaml
from yaml.events import (AliasEvent, DocumentStartEvent, MappingEndEvent, MappingStartEvent,
                         ScalarEvent, SequenceEndEvent, SequenceStartEvent, StreamEndEvent)

from .unity import unity_to_ros_position, unity_to_ros_quaternion, unity_to_ros_scale

FORMAT_VERSION = 1                # the version of a document that does not state one
VERSIONS = (1, 2)                 # the versions this reader reads
QUATERNION_TOLERANCE = 1e-3
TOP_LEVEL_KEYS = {"version", "frame", "name", "description", "object_descriptors", "keyframes"}
V1_KINDS = ("pick", "place")
KINDS = ("pick", "place", "trajectory", "articulate", "insert", "release")
KEYFRAME_KEYS = {"pick": {"type", "object_descriptor"},
                 "place": {"type", "object_descriptor", "place_pose"},
                 "trajectory": {"type", "object_descriptor", "poses", "speed", "times", "tolerance"},
                 "articulate": {"type", "object_descriptor", "axis", "angle", "speed"},
                 "insert": {"type", "object_descriptor", "direction", "depth", "speed"},
                 "release": {"type", "object_descriptor"}}
HOLDING_KINDS = ("trajectory", "articulate", "insert")     # need their object held, keep holding it
RULE_KEYS = ("type", "color", "size", "region", "nearest_to", "farthest_from", "rank")
RULE_PROPERTIES = ("type", "color", "size", "region")      # a rule names at least one
COLOR_NAMES = ("red", "green", "blue", "yellow", "orange", "purple", "cyan", "magenta", "white",
               "black", "gray", "brown")

# Version 2 keyframes (docs/mtdf.md, "Version 2")
MAX_TRAJECTORY_POSES = 1000       # poses in one trajectory keyframe (~12,000 YAML nodes)
MAX_TRAJECTORY_SPEED = 2.0        # m/s along the path
DEFAULT_POSITION_TOLERANCE = 0.001    # m, per axis of the object frame
DEFAULT_ROTATION_TOLERANCE = 0.01     # rad, per axis of the object frame
MIN_DIRECTION_NORM = 1e-6         # a direction or axis shorter than this gives no direction
MAX_ARTICULATE_ANGLE = 2 * math.pi
DEFAULT_ARTICULATE_SPEED = 0.5    # rad/s
MAX_ARTICULATE_SPEED = 2 * math.pi
MAX_INSERT_DEPTH = 0.5            # m
DEFAULT_INSERT_SPEED = 0.01       # m/s
MAX_INSERT_SPEED = 0.1            # m/s
MAX_RULE_RANK = 10000

# Limits (docs/mtdf.md, "Limits"). All are checked before the value concerned is built.
MAX_DOCUMENT_CHARS = 1 << 20      # characters of text (1 MiB)
MAX_SCALAR_CHARS = 4096           # characters in any one scalar (key or value)
MAX_NAME_CHARS = 256              # the task's name and every object id
MAX_DEPTH = 32                    # nested collections, aliased content counted where it is used
MAX_NODES = 20000                 # scalars + collections, an alias counting all the nodes it stands for
MAX_PROBLEMS = 100                # problems listed in one MtdfError (then one "N more" line)
MAX_PROBLEM_CHARS = 300           # characters in one Problem.text
SHOWN_VALUE_CHARS = 40            # a value quoted in a message is cut after this many characters
ERROR_STR_PROBLEMS = 5            # problems in str(MtdfError), then "and N more"

# PyYAML's own parser is ~20x slower than libyaml's; it is used only without libyaml and,
# for the familiar wording of a syntax error, on the first few KiB of a document.
_LOADER = yaml.CSafeLoader if getattr(yaml, "__with_libyaml__", False) else yaml.SafeLoader
_PURE_WORDING_CHARS = 2048

_TAG = "tag:yaml.org,2002:"
_STR_TAG, _SEQ_TAG, _MAP_TAG, _MERGE_TAG = _TAG + "str", _TAG + "seq", _TAG + "map", _TAG + "merge"
_SCALAR_TAGS = {_TAG + t for t in ("null", "bool", "int", "float", "binary", "timestamp", "str")}
_SURROGATE = re.compile(r"[\ud800-\udfff]")
_NON_PRINTABLE = yaml.reader.Reader.NON_PRINTABLE          # what PyYAML's reader refuses
_LINE_BREAK = re.compile("\r\n|[\r\n\x85\u2028\u2029]")   # YAML's line breaks, as PyYAML counts them
# from a line's start, characters that are neither a tab nor a comment's "#" (at the line's
# start or after a blank), then a tab
_TAB_BEFORE_COMMENT = re.compile("(?:\\A|(?<=[\r\n\x85\u2028\u2029]))"
                                 "(?:[^\t# \r\n\x85\u2028\u2029]| (?!#)|(?<=[^ \t\r\n\x85\u2028\u2029])#)*\t")
_PLAIN_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,39}\Z")


class MtdfError(ValueError):
    """The task is not valid MTDF; `errors` lists every problem found (at most MAX_PROBLEMS
    and a last one saying how many more there were)."""

    def __init__(self, errors):
        self.errors = list(errors)
        shown = "; ".join(e.text for e in self.errors[:ERROR_STR_PROBLEMS])
        if len(self.errors) > ERROR_STR_PROBLEMS:
            shown += f"; and {len(self.errors) - ERROR_STR_PROBLEMS} more"
        super().__init__(shown)

    @property
    def first(self):
        return self.errors[0]


@dataclass
class Problem:
    text: str
    keyframe: int = -1          # index into keyframes, -1 for the task as a whole
    line: int = 0               # 1-based YAML line, 0 when unknown


@dataclass
class Keyframe:
    """One keyframe, every pose and vector in the ROS frame relative to the task origin.
    The fields a kind does not use are None."""
    index: int
    type: str                   # one of KINDS ("pick" or "place" in version 1)
    object: str                 # a descriptor name (an object id, or a rule's name)
    position: np.ndarray = None       # place: the place pose's position (3,)
    orientation: np.ndarray = None    # place: its quaternion x, y, z, w (unit)
    line: int = 0
    poses: np.ndarray = None          # trajectory: (n, 7) x y z qx qy qz qw, unit quaternions
    times: np.ndarray = None          # trajectory: (n,) s from the first pose, or None (speed)
    speed: float = None               # trajectory m/s, or None (times); articulate rad/s; insert m/s
    tolerance_position: np.ndarray = None   # trajectory: (3,) m per axis of the object frame
    tolerance_rotation: np.ndarray = None   # trajectory: (3,) rad per axis, math.inf = free
    axis_point: np.ndarray = None     # articulate: a point on the axis (3,)
    axis_direction: np.ndarray = None  # articulate: the axis (3,), unit
    angle: float = None               # articulate: rad, right-handed about axis_direction
    direction: np.ndarray = None      # insert: (3,), unit
    depth: float = None               # insert: m


@dataclass
class Rule:
    """A rule descriptor (version 2): which scene object a name stands for, resolved by the
    planner (lfd_task_planner.task.rules). Points and regions are in the ROS frame relative
    to the task origin."""
    name: str
    type: str = None
    color: str = None                 # one of COLOR_NAMES
    size_min: np.ndarray = None       # (3,) m, sorted descending
    size_max: np.ndarray = None       # (3,) m, sorted descending
    region: dict = None               # {"box": (center, size)} or {"cylinder": (center, radius, height)}
    nearest_to: np.ndarray = None     # (3,)
    farthest_from: np.ndarray = None  # (3,)
    rank: int = 0
    line: int = 0


@dataclass
class Task:
    object_descriptors: list          # descriptor names (ids and rule names) in declaration order
    keyframes: list
    version: int = FORMAT_VERSION
    frame: str = "ros"
    name: str = ""
    places: dict = field(default_factory=dict)   # object -> index of its last place
    rules: dict = field(default_factory=dict)    # rule name -> Rule (version 2)


# -- messages ------------------------------------------------------------------------------
def _clip(text, limit=MAX_PROBLEM_CHARS):
    return text if len(text) <= limit else text[:limit - 1] + "…"


def _scalar_repr(v, room):
    if isinstance(v, str):
        return repr(v[:room + 1])               # repr escapes surrogates and control characters
    if isinstance(v, (bytes, bytearray)):
        return repr(bytes(v[:room + 1]))
    if isinstance(v, int) and not isinstance(v, bool) and v.bit_length() > 64:
        try:
            digits = str(abs(v))
        except ValueError:                       # beyond Python's int-to-text limit
            return f"<integer of ~{int(v.bit_length() * math.log10(2)) + 1} digits>"
        return f"{'-' if v < 0 else ''}{digits[:12]}…({len(digits)} digits)"
    return repr(v)


def _short(value, limit=SHOWN_VALUE_CHARS):
    """repr-like text of a value read from YAML, at most `limit` characters and "…": the
    walk stops as soon as enough is written, so a huge (or alias-expanded) value costs
    nothing."""
    out, room = [], [limit + 1]

    def emit(s):
        out.append(s[:room[0]])
        room[0] -= len(s)

    def walk(v, depth):
        if room[0] <= 0:
            return
        if depth > MAX_DEPTH + 1:
            emit("…")
        elif isinstance(v, dict):
            emit("{")
            for i, (k, x) in enumerate(v.items()):
                if room[0] <= 0:
                    return
                if i:
                    emit(", ")
                walk(k, depth + 1)
                emit(": ")
                walk(x, depth + 1)
            emit("}")
        elif isinstance(v, (list, tuple)):
            emit("[")
            for i, x in enumerate(v):
                if room[0] <= 0:
                    return
                if i:
                    emit(", ")
                walk(x, depth + 1)
            emit("]")
        else:
            emit(_scalar_repr(v, room[0]))

    walk(value, 0)
    text = "".join(out)
    return text if len(text) <= limit else text[:limit] + "…"


def _tag_name(tag):
    return "!!" + tag[len(_TAG):] if tag.startswith(_TAG) else _short(tag)


def _field(path):
    """(keyframe index or -1, field text) of a path of keys and indexes from the root."""
    keyframe = -1
    if len(path) >= 2 and path[0] == "keyframes" and type(path[1]) is int:
        keyframe, path = path[1], path[2:]
    text = ""
    for p in path:
        if type(p) is int:
            text += f"[{p}]"
        elif isinstance(p, str) and _PLAIN_KEY.match(p):
            text += f".{p}" if text else p
        else:
            text += f"[{_short(p, 30)}]"
    return keyframe, text


def _problem(body, keyframe=-1, line=0):
    where = f"keyframe {keyframe}" if keyframe >= 0 else "task"
    return Problem(_clip(f"{where}{f' (line {line})' if line else ''}: {body}"), keyframe, line)


def _at_path(path, line, body):
    keyframe, name = _field(path)
    return _problem(f"{name}: {body}" if name else body, keyframe, line)


def _refuse(problems, unlisted=0):
    problems = list(problems)
    unlisted += max(0, len(problems) - MAX_PROBLEMS)
    if unlisted:
        problems = problems[:MAX_PROBLEMS] + [Problem(f"task: {unlisted} more problems not listed")]
    raise MtdfError(problems)


class _Refusal(Exception):
    """A problem that stops reading at once (a limit, or YAML that cannot be read)."""

    def __init__(self, problem):
        super().__init__(problem.text)
        self.problem = problem


def _yaml_problem(line, column, text):
    return Problem(_clip(f"not valid YAML: line {line + 1}, column {column + 1}: {text}"), line=line + 1)


# -- reading the YAML ----------------------------------------------------------------------
class _Map(dict):
    """A YAML mapping as read, plus where it and each of its values start (1-based lines)."""
    __slots__ = ("line", "lines")


class _Seq(list):
    """A YAML sequence as read, plus where it and each of its items start."""
    __slots__ = ("line", "lines")


class _Frame:
    """An open collection while its events arrive."""
    __slots__ = ("value", "lines", "is_map", "anchor", "size", "height", "key", "want_key", "first", "flow")

    def __init__(self, value, is_map, anchor, flow):
        self.value, self.lines, self.is_map, self.anchor, self.flow = value, value.lines, is_map, anchor, flow
        self.size, self.height, self.want_key = 1, 1, True     # height: levels of collections
        self.key = None
        self.first = {}                 # key -> (line, column) of its first occurrence (mappings)


def _position(text, index):
    """(0-based line, column) of a character index, counting line breaks as YAML does."""
    line, start = 0, 0
    for m in _LINE_BREAK.finditer(text, 0, index):
        line, start = line + 1, m.end()
    return line, index - start


def _check_text(text):
    if isinstance(text, (bytes, bytearray)):
        if len(text) > 4 * MAX_DOCUMENT_CHARS:
            raise MtdfError([Problem(f"task: the document has {len(text):,} bytes; MTDF documents "
                                     f"are limited to {MAX_DOCUMENT_CHARS:,} characters")])
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise MtdfError([Problem(f"task: the document is not UTF-8 (byte {exc.start})")]) from None
    if not isinstance(text, str):
        raise MtdfError([Problem(f"task: an MTDF document is text, not {type(text).__name__}")])
    if len(text) > MAX_DOCUMENT_CHARS:
        raise MtdfError([Problem(f"task: the document has {len(text):,} characters; MTDF documents "
                                 f"are limited to {MAX_DOCUMENT_CHARS:,} (1 MiB)")])
    bad = _NON_PRINTABLE.search(text)
    if bad:
        line, column = _position(text, bad.start())
        ch = ord(bad.group())
        what = "a lone surrogate, which UTF-8 cannot encode" if 0xD800 <= ch <= 0xDFFF else \
            "special characters are not allowed"
        raise MtdfError([_yaml_problem(line, column, f"unacceptable character #x{ch:04x}: {what}")])
    return text


def _syntax_problem(text, exc):
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc)
    if mark is None:
        return Problem(_clip(f"not valid YAML: {problem}"))
    head = text[:mark.index + 256]
    if _LOADER is not yaml.SafeLoader and mark.index <= _PURE_WORDING_CHARS and \
            head.count("[") + head.count("{") <= 2 * MAX_DEPTH:
        # PyYAML words its errors better ("expected ',' or '}', but got '<scalar>'" where
        # libyaml says "did not find expected ',' or '}'"); it reads a short head in time
        # unless deep flow nesting makes its scanner slow (its work per token grows with it)
        loader = yaml.SafeLoader(head)
        depth = 0
        try:
            while depth <= MAX_DEPTH and not loader.check_event(StreamEndEvent):
                kind = type(loader.get_event())
                if kind is MappingStartEvent or kind is SequenceStartEvent:
                    depth += 1
                elif kind is MappingEndEvent or kind is SequenceEndEvent:
                    depth -= 1
        except yaml.YAMLError as pure:
            m = getattr(pure, "problem_mark", None)
            if m is not None and pure.problem and (m.index == mark.index or
                                                   (m.line, m.column) == (mark.line, mark.column)):
                problem, mark = pure.problem, m       # (libyaml puts the stream's end a line on)
        except ValueError:                            # PyYAML's scanner on "\U00110000"
            pass
        finally:
            loader.dispose()
    return _yaml_problem(mark.line, mark.column, _clip(problem, 200))


def _read(text):
    """((value, line of the root), soft problems) of the one YAML document in text; raises
    MtdfError for what stops the reading."""
    soft = []                               # problems that do not stop the reading
    stack = []
    spans = [] if "\t" in text else None    # quoted and block scalars, for _misplaced_tab
    loader = _LOADER(text)
    try:
        result = _build(loader, stack, soft, spans)
        tab = _misplaced_tab(text, spans) if spans is not None else None
        if tab is not None:
            line, column = _position(text, tab)
            raise MtdfError([_yaml_problem(line, column, "found character '\\t' that cannot start any token")])
        return result, soft
    except yaml.YAMLError as exc:
        problem = _syntax_problem(text, exc)
        if getattr(exc, "problem", None) == "found invalid Unicode character escape code":
            # libyaml's word for "\ud800" (PyYAML's own reader lets it through, see _build)
            _, name = _field(_path(stack))
            problem = Problem(_clip(f"{problem.text} ({name + ': ' if name else ''}a lone surrogate "
                                    f"U+D800..U+DFFF or a code beyond U+10FFFF, which UTF-8 cannot "
                                    f"encode)"), line=problem.line)
        raise MtdfError([problem]) from None
    except MtdfError:
        raise
    except ValueError as exc:               # PyYAML's own scanner on "\U00110000": chr() fails
        raise MtdfError([Problem(_clip(f"not valid YAML: {exc}"))]) from None
    except _Refusal as exc:
        raise MtdfError([exc.problem]) from None
    finally:
        loader.dispose()


def _misplaced_tab(text, spans):
    """Index of the first tab PyYAML's scanner refuses, or None: it takes tabs only inside
    quoted values, block scalars' content and comments (libyaml takes them between tokens and
    in unquoted values too). Quoted values and block content are masked, then one regular
    expression finds a tab before any comment of its line: linear, in C."""
    pieces, at = [], 0
    for start, end, style in spans:
        if style in "|>":                   # the content starts on the line after the header
            m = _LINE_BREAK.search(text, start, end)
            start = m.end() if m else end
        pieces += [text[at:start], "x" * (end - start)]
        at = end
    pieces.append(text[at:])
    m = _TAB_BEFORE_COMMENT.search("".join(pieces))
    return m.end() - 1 if m else None


def _path(stack):
    """Keys and indexes from the root to where the reading is."""
    path = []
    for f in stack:
        if not f.is_map:
            path.append(len(f.value))
        elif not f.want_key:
            path.append(f.key)
        else:
            break
    return tuple(path)


def _build(loader, stack, soft, spans):
    resolver = yaml.resolver.Resolver()
    constructor = yaml.constructor.SafeConstructor()
    cache = {}                  # (text, implicit, tag) -> (value, tag) of short scalars
    anchors = {}                # name -> (value, nodes, height), or None while it is open
    nodes = 0
    root, root_line, documents = None, 0, 0

    def refuse(mark, body):
        keyframe, name = _field(_path(stack))
        where = f"keyframe {keyframe}" if keyframe >= 0 else "task"
        line = mark.line + 1
        text = f"{where} (line {line}, column {mark.column + 1}): {name + ': ' if name else ''}{body}"
        raise _Refusal(Problem(_clip(text), keyframe, line))

    def note(line, body):
        if len(soft) < MAX_PROBLEMS:
            soft.append(_at_path(_path(stack), line, body))
        else:
            soft.append(None)           # counted, not written

    def attach(value, size, height, line, column, tag):
        """A finished node into the open collection (or as the root)."""
        nonlocal root, root_line
        if not stack:
            root, root_line = value, line
            return
        top = stack[-1]
        top.size += size
        if height >= top.height:
            top.height = height + 1
        if not top.is_map:
            top.value.append(value)
            top.lines.append(line)
        elif top.want_key:
            if type(value) is _Map or type(value) is _Seq:
                refuse(_Mark(line, column), "a mapping key must be a plain value, not a collection")
            if tag == _MERGE_TAG:
                refuse(_Mark(line, column), "merge keys ('<<') are not supported; write the fields out")
            first = top.first.get(value)
            if first is None:
                top.first[value] = (line, column)
            else:
                where, again = f"line {line}", f"line {first[0]}"
                if first[0] == line:
                    where, again = f"{where}, column {column + 1}", f"{again}, column {first[1] + 1}"
                note(line, f"duplicate key {_short(value)} at {where} (first at {again})")
            top.key, top.want_key = value, False
        else:
            top.value[top.key] = value          # a duplicate's value wins, as in YAML; refused anyway
            top.lines[top.key] = line
            top.want_key = True

    while True:
        event = loader.get_event()
        kind = type(event)
        if kind is ScalarEvent:
            text = event.value
            mark = event.start_mark
            if len(text) > MAX_SCALAR_CHARS:
                refuse(mark, f"a value of {len(text):,} characters; values are limited to "
                             f"{MAX_SCALAR_CHARS:,}")
            nodes += 1
            if nodes > MAX_NODES:
                refuse(mark, f"more than {MAX_NODES:,} YAML nodes")
            anchor = event.anchor
            if anchor is not None and anchor in anchors:
                refuse(mark, f"found duplicate anchor {_short(anchor)}")
            if not event.style:
                if "?" in text[1:] and stack and stack[-1].flow:
                    # PyYAML ends a plain value at "?" inside [...] and {...}, libyaml does not
                    refuse(mark, f"{_short(text)}: YAML readers disagree on a '?' inside an unquoted value "
                                 f"in [...] or {{...}}; quote the value")
            elif spans is not None:
                spans.append((mark.index, event.end_mark.index, event.style))
            tag = event.tag
            short = len(text) <= 64
            hit = cache.get((text, event.implicit, tag)) if short else None
            if hit is not None:
                value, tag = hit
            else:
                if _SURROGATE.search(text):     # only PyYAML's own scanner lets "\ud800" through
                    ch = ord(_SURROGATE.search(text).group())
                    note(mark.line + 1, f"{_short(text)} holds a lone surrogate (U+{ch:04X}), which "
                                        f"UTF-8 cannot encode")
                    short = False
                key = (text, event.implicit, tag)
                if tag is None or tag == "!":
                    tag = resolver.resolve(yaml.ScalarNode, text, event.implicit)
                value = text
                if tag == _STR_TAG or (tag == _MERGE_TAG and stack and stack[-1].is_map
                                       and stack[-1].want_key):
                    pass                        # a merge key is refused by attach()
                elif tag in _SCALAR_TAGS:
                    node = yaml.ScalarNode(tag, text, mark, event.end_mark, event.style)
                    try:
                        value = constructor.yaml_constructors[tag](constructor, node)
                    except Exception as exc:    # noqa: BLE001 - PyYAML raises ValueError, KeyError, ...
                        refuse(mark, f"{_short(text)} cannot be read as {_tag_name(tag)} "
                                     f"({type(exc).__name__})")
                else:
                    refuse(mark, f"could not determine a constructor for the tag {_tag_name(tag)}")
                if short and tag != _MERGE_TAG and type(value) in (str, int, float, bool, type(None)):
                    cache[key] = (value, tag)
            if anchor is not None:
                anchors[anchor] = (value, 1, 0)
            attach(value, 1, 0, mark.line + 1, mark.column, tag)
        elif kind is MappingStartEvent or kind is SequenceStartEvent:
            mark = event.start_mark
            nodes += 1
            if nodes > MAX_NODES:
                refuse(mark, f"more than {MAX_NODES:,} YAML nodes")
            anchor = event.anchor
            if anchor is not None and anchor in anchors:
                refuse(mark, f"found duplicate anchor {_short(anchor)}")
            if len(stack) >= MAX_DEPTH:
                refuse(mark, f"nested more than {MAX_DEPTH} levels deep")
            is_map = kind is MappingStartEvent
            if stack and stack[-1].is_map and stack[-1].want_key:
                refuse(mark, "a mapping key must be a plain value, not a collection")
            if event.tag not in (None, "!", _MAP_TAG if is_map else _SEQ_TAG):
                refuse(mark, f"the tag {_tag_name(event.tag)} is not supported here")
            value = _Map() if is_map else _Seq()
            value.line = mark.line + 1
            value.lines = {} if is_map else []
            if anchor is not None:
                anchors[anchor] = None
            stack.append(_Frame(value, is_map, anchor, bool(event.flow_style) or (bool(stack) and stack[-1].flow)))
        elif kind is MappingEndEvent or kind is SequenceEndEvent:
            frame = stack.pop()
            if frame.anchor is not None:
                anchors[frame.anchor] = (frame.value, frame.size, frame.height)
            attach(frame.value, frame.size, frame.height, frame.value.line, 0, None)
        elif kind is AliasEvent:
            mark = event.start_mark
            if event.anchor not in anchors:
                refuse(mark, f"found undefined alias {_short(event.anchor)}")
            target = anchors[event.anchor]
            if target is None:
                refuse(mark, f"the alias {_short(event.anchor)} refers to a collection that contains it")
            value, size, height = target
            nodes += size
            if nodes > MAX_NODES:
                refuse(mark, f"more than {MAX_NODES:,} YAML nodes (aliases counted as what they stand for)")
            if len(stack) + height > MAX_DEPTH:
                refuse(mark, f"nested more than {MAX_DEPTH} levels deep (through the alias "
                             f"{_short(event.anchor)})")
            attach(value, size, height, mark.line + 1, mark.column, None)
        elif kind is DocumentStartEvent:
            documents += 1
            if documents > 1:
                mark = event.start_mark
                raise _Refusal(_yaml_problem(mark.line, mark.column, "expected a single document in the "
                                             "stream, but found another document"))
            anchors.clear()
        elif kind is StreamEndEvent:
            return root, root_line


class _Mark:
    __slots__ = ("line", "column")

    def __init__(self, line, column):
        self.line, self.column = line - 1, column


# -- the task ------------------------------------------------------------------------------
def _line_of(mapping, key, default=0):
    lines = getattr(mapping, "lines", None)
    if isinstance(lines, dict):
        return lines.get(key, default)
    return default


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _a(kind):
    return "an" if kind[0] in "aeiou" else "a"


def _lines_of(seq, n, default):
    lines = getattr(seq, "lines", None)
    return lines if isinstance(lines, list) and len(lines) == n else [default] * n


def parse(text, scene_objects=None):
    """Task from MTDF YAML text; scene_objects (ids in the planning scene), when given, must
    hold every descriptor that is an id (rules are resolved by the planner). Raises MtdfError
    with every problem found."""
    text = _check_text(text)
    (data, root_line), problems = _read(text)
    if problems:                          # duplicate keys, lone surrogates: YAML's reading is unsafe
        _refuse(problems[:MAX_PROBLEMS], len(problems) - min(len(problems), MAX_PROBLEMS))
    problems = []

    unlisted = [0]

    def bad(body, keyframe=-1, line=0):
        if len(problems) < MAX_PROBLEMS:
            problems.append(_problem(body, keyframe, line))
        else:
            unlisted[0] += 1

    if not isinstance(data, dict):
        raise MtdfError([Problem("task: the document must be a mapping with object_descriptors "
                                 "and keyframes", line=root_line)])
    for key in sorted(set(data) - TOP_LEVEL_KEYS, key=_short):
        bad(f"unknown top-level key {_short(key)}", line=_line_of(data, key))
    version = data.get("version", FORMAT_VERSION)
    if type(version) is not int or version not in VERSIONS:
        bad(f"version: {_short(version)} is not supported (this planner reads version 1 or 2, "
            f"the integer)", line=_line_of(data, "version"))
    v2 = type(version) is int and version == 2    # anything else is checked as version 1
    frame = data.get("frame", "ros")
    if not isinstance(frame, str) or frame not in ("ros", "unity"):
        bad(f"frame: {_short(frame)} is neither 'ros' nor 'unity'", line=_line_of(data, "frame"))
    unity = frame == "unity"
    name = data.get("name", "")
    if not isinstance(name, str):
        bad(f"name: must be text (quote it), got {_short(name)}", line=_line_of(data, "name"))
        name = ""
    elif len(name) > MAX_NAME_CHARS:
        bad(f"name: {len(name):,} characters; a name is limited to {MAX_NAME_CHARS}",
            line=_line_of(data, "name"))
    if "description" in data and not isinstance(data["description"], str):
        bad(f"description: must be text (quote it), got {_short(data['description'])}",
            line=_line_of(data, "description"))

    if v2:
        descriptors, rules = _descriptors_v2(data, scene_objects, unity, bad)
    else:
        descriptors, rules = _descriptors_v1(data, scene_objects, bad), {}
    declared = set(descriptors)

    raw = data.get("keyframes")
    if not isinstance(raw, list) or not raw:
        bad("keyframes: must be a non-empty list", line=_line_of(data, "keyframes"))
        raw = []
    item_lines = getattr(raw, "lines", None) or [0] * len(raw)
    kinds = "pick, place, trajectory, articulate, insert or release" if v2 else "pick or place"

    keyframes, holding, held_since, held_line, places = [], None, -1, 0, {}
    for i, (kf, line) in enumerate(zip(raw, item_lines)):
        if not isinstance(kf, dict):
            bad("must be a mapping with type and object_descriptor", i, line)
            continue
        kind = kf.get("type")
        if not isinstance(kind, str) or kind not in KEYFRAME_KEYS:
            bad(f"type: unknown keyframe type {_short(kind)} ({kinds})", i, _line_of(kf, "type", line))
            continue
        if not v2 and kind not in V1_KINDS:
            bad(f"type: {_a(kind)} {kind} keyframe needs version: 2", i, _line_of(kf, "type", line))
        for key in sorted(set(kf) - KEYFRAME_KEYS[kind], key=_short):
            bad(f"unknown field {_short(key)} for {_a(kind)} {kind} keyframe", i, _line_of(kf, key, line))
        obj = kf.get("object_descriptor")
        if not isinstance(obj, str) or not obj:
            bad("object_descriptor: missing or not a string", i, line)
            continue
        if obj not in declared:
            bad(f"object_descriptor: {_short(obj)} is not declared in object_descriptors", i,
                _line_of(kf, "object_descriptor", line))
        keyframe = Keyframe(i, kind, obj, line=line)
        why = f"holding {_short(holding)}" if holding else "holding nothing"
        if kind == "pick":
            if holding is not None and holding != obj:
                bad(f"picks {_short(obj)} while still holding {_short(holding)} (picked at keyframe "
                    f"{held_since})", i, line)
            elif holding == obj:
                bad(f"picks {_short(obj)} again: it is already held since keyframe {held_since}", i, line)
            holding, held_since, held_line = obj, i, line
        elif kind == "place":
            if holding != obj:
                bad(f"places {_short(obj)} without a preceding pick of it ({why})", i, line)
            holding = None
            keyframe.position, keyframe.orientation = _place_pose(
                kf.get("place_pose"), i, _line_of(kf, "place_pose", line), bad)
            places[obj] = i
            if keyframe.position is not None and unity:
                keyframe.position = np.array(unity_to_ros_position(keyframe.position))
                keyframe.orientation = np.array(unity_to_ros_quaternion(keyframe.orientation))
        elif kind == "release":
            if holding != obj:
                bad(f"releases {_short(obj)} without a preceding pick of it ({why})", i, line)
            holding = None
        else:
            if holding != obj:
                verb = {"trajectory": "moves {} along a path", "articulate": "turns {}",
                        "insert": "inserts {}"}[kind].format(_short(obj))
                bad(f"{verb} without holding it ({why}); {_a(kind)} {kind} keyframe needs its object picked "
                    f"before", i, line)
            {"trajectory": _trajectory, "articulate": _articulate, "insert": _insert}[kind](
                kf, keyframe, i, line, unity, bad)
        keyframes.append(keyframe)
    if holding is not None:
        bad(f"the task ends while {_short(holding)} (picked at keyframe {held_since}) is still held",
            held_since, held_line)
    if problems:
        _refuse(problems, unlisted[0])
    return Task(list(descriptors), keyframes, version, frame, name, places, rules)


def _descriptors_v1(data, scene_objects, bad):
    """Object ids of a version 1 document (exactly as the version 1 reader)."""
    descriptors = data.get("object_descriptors")
    line = _line_of(data, "object_descriptors")
    if not isinstance(descriptors, list) or not descriptors or \
            not all(isinstance(d, str) and d for d in descriptors):
        rules = isinstance(descriptors, list) and any(isinstance(d, dict) for d in descriptors)
        bad("object_descriptors: must be a non-empty list of object ids (strings)"
            + (" (rule descriptors need version: 2)" if rules else ""), line=line)
        return [d for d in descriptors if isinstance(d, str)] if isinstance(descriptors, list) else []
    seen = set()
    for i, d in enumerate(descriptors):
        if len(d) > MAX_NAME_CHARS:
            bad(f"object_descriptors[{i}]: {len(d):,} characters; an object id is limited to "
                f"{MAX_NAME_CHARS}", line=line)
        elif d in seen:
            bad(f"object_descriptors: {_short(d)} is listed twice", line=line)
        seen.add(d)
    if scene_objects is not None:
        for d in descriptors:
            if d not in scene_objects:
                bad(f"object_descriptors: {_short(d)} is not an object of the planning scene", line=line)
    return descriptors


def _descriptors_v2(data, scene_objects, unity, bad):
    """(descriptor names in order, rules by name) of a version 2 document: each item an object
    id or a rule mapping {name, rule}."""
    descriptors = data.get("object_descriptors")
    line = _line_of(data, "object_descriptors")
    if not isinstance(descriptors, list) or not descriptors:
        bad("object_descriptors: must be a non-empty list of object ids (strings) and rules "
            "({name, rule})", line=line)
        return [], {}
    names, rules, first = [], {}, {}
    for j, (d, dline) in enumerate(zip(descriptors, _lines_of(descriptors, len(descriptors), line))):
        where = f"object_descriptors[{j}]"
        if isinstance(d, str) and d:
            name = d
            if len(d) > MAX_NAME_CHARS:
                bad(f"{where}: {len(d):,} characters; an object id is limited to {MAX_NAME_CHARS}", line=dline)
                continue
            if scene_objects is not None and d not in scene_objects:
                bad(f"object_descriptors: {_short(d)} is not an object of the planning scene", line=dline)
        elif isinstance(d, dict):
            name, rule = _rule(d, where, dline, unity, bad)
            if name is None:
                continue
        else:
            bad(f"{where}: must be an object id (a string) or a rule ({{name, rule}}), got {_short(d)}",
                line=dline)
            continue
        if name in first:
            bad(f"object_descriptors: {_short(name)} is listed twice (object_descriptors[{first[name]}] "
                f"and [{j}])", line=dline)
            continue
        first[name] = j
        names.append(name)
        if isinstance(d, dict) and rule is not None:
            rules[name] = rule
    return names, rules


def _rule(d, where, line, unity, bad):
    """(name or None, Rule or None) of a rule descriptor {name, rule}, every problem reported."""
    for key in sorted(set(d) - {"name", "rule"}, key=_short):
        bad(f"{where}: unknown field {_short(key)} (a rule descriptor has name and rule)",
            line=_line_of(d, key, line))
    name = d.get("name")
    nline = _line_of(d, "name", line)
    if not isinstance(name, str) or not name:
        bad(f"{where}.name: missing or not a string (the name keyframes use in object_descriptor)"
            + (f", got {_short(name)}" if "name" in d else ""), line=nline)
        name = None
    elif len(name) > MAX_NAME_CHARS:
        bad(f"{where}.name: {len(name):,} characters; a name is limited to {MAX_NAME_CHARS}", line=nline)
        name = None
    spec = d.get("rule")
    rline = _line_of(d, "rule", line)
    where = f"{where}.rule"
    if not isinstance(spec, dict):
        bad(f"{where}: {'missing' if 'rule' not in d else 'must be a mapping, got ' + _short(spec)}; a rule "
            f"has at least one of {', '.join(RULE_PROPERTIES)} (and nearest_to or farthest_from, rank)",
            line=rline)
        return name, None
    ok = [True]

    def fail(body, at):
        ok[0] = False
        bad(body, line=at)

    for key in sorted(set(spec) - set(RULE_KEYS), key=_short):
        fail(f"{where}: unknown field {_short(key)} ({', '.join(RULE_KEYS)})", _line_of(spec, key, rline))
    if not any(k in spec for k in RULE_PROPERTIES):
        fail(f"{where}: names no property; give at least one of {', '.join(RULE_PROPERTIES)}", rline)
    rule = Rule(name or "", line=line)
    at = {k: _line_of(spec, k, rline) for k in RULE_KEYS}
    if "type" in spec:
        v = spec["type"]
        if not isinstance(v, str) or not v:
            fail(f"{where}.type: must be text (the scene object's type), got {_short(v)}", at["type"])
        elif len(v) > MAX_NAME_CHARS:
            fail(f"{where}.type: {len(v):,} characters; a type is limited to {MAX_NAME_CHARS}", at["type"])
        else:
            rule.type = v
    if "color" in spec:
        v = spec["color"]
        if not isinstance(v, str) or v not in COLOR_NAMES:
            fail(f"{where}.color: {_short(v)} is not a colour name ({', '.join(COLOR_NAMES)})", at["color"])
        else:
            rule.color = v
    if "size" in spec:
        v, sline = spec["size"], at["size"]
        if not isinstance(v, dict) or not v or not set(v) <= {"min", "max"}:
            fail(f"{where}.size: must be a mapping with min and/or max, each [x, y, z] in m, got {_short(v)}",
                 sline)
        else:
            for key in ("min", "max"):
                if key in v:
                    sizes = _numbers(v[key], 3, f"{where}.size.{key}", "3 numbers (m)", -1,
                                     _line_of(v, key, sline), lambda b, k, ln: fail(b, ln))
                    if sizes is not None and min(sizes) < 0:
                        fail(f"{where}.size.{key}: {_short(sizes, 80)} has a negative extent",
                             _line_of(v, key, sline))
                    elif sizes is not None:
                        setattr(rule, f"size_{key}", np.sort(np.array(sizes))[::-1].copy())
            if rule.size_min is not None and rule.size_max is not None and \
                    np.any(rule.size_min > rule.size_max):
                fail(f"{where}.size: min {_short(list(map(float, rule.size_min)), 60)} exceeds max "
                     f"{_short(list(map(float, rule.size_max)), 60)} (each sorted descending): it matches "
                     f"nothing", sline)
    if "region" in spec:
        rule.region = _region(spec["region"], f"{where}.region", at["region"], unity, fail)
    for key in ("nearest_to", "farthest_from"):
        if key in spec:
            point = _numbers(spec[key], 3, f"{where}.{key}", "3 numbers [x, y, z] (m)", -1, at[key],
                             lambda b, k, ln: fail(b, ln))
            if point is not None:
                setattr(rule, key, np.array(unity_to_ros_position(point) if unity else point))
    if "nearest_to" in spec and "farthest_from" in spec:
        fail(f"{where}: nearest_to and farthest_from both given; a rule orders by one of them",
             at["farthest_from"])
    if "rank" in spec:
        v = spec["rank"]
        if type(v) is not int or v < 0 or v > MAX_RULE_RANK:
            fail(f"{where}.rank: must be an integer from 0 to {MAX_RULE_RANK:,} (0: the first in order), got "
                 f"{_short(v)}", at["rank"])
        elif "nearest_to" not in spec and "farthest_from" not in spec:
            fail(f"{where}.rank: needs nearest_to or farthest_from (the order it counts in)", at["rank"])
        else:
            rule.rank = v
    return name, (rule if ok[0] and name is not None else None)


def _region(v, where, line, unity, fail):
    """{"box": (center, size)} or {"cylinder": (center, radius, height)}, or None after reporting."""
    if not isinstance(v, dict) or len(v) != 1 or not set(v) <= {"box", "cylinder"}:
        fail(f"{where}: must be a mapping with one of box {{center, size}} or cylinder {{center, radius, "
             f"height}}, got {_short(v)}", line)
        return None
    kind = next(iter(v))
    spec, sline = v[kind], _line_of(v, kind, line)
    where = f"{where}.{kind}"
    keys = ("center", "size") if kind == "box" else ("center", "radius", "height")
    if not isinstance(spec, dict):
        fail(f"{where}: must be a mapping with {', '.join(keys)}, got {_short(spec)}", sline)
        return None
    good = True
    for key in sorted(set(spec) - set(keys), key=_short):
        fail(f"{where}: unknown field {_short(key)} ({', '.join(keys)})", _line_of(spec, key, sline))
        good = False
    for key in keys:
        if key not in spec:
            fail(f"{where}: {key} is missing", sline)
            good = False
    if not good:
        return None
    report = lambda b, k, ln: fail(b, ln)     # noqa: E731
    center = _numbers(spec["center"], 3, f"{where}.center", "3 numbers [x, y, z] (m)", -1,
                      _line_of(spec, "center", sline), report)
    if kind == "box":
        size = _numbers(spec["size"], 3, f"{where}.size", "3 numbers (m)", -1, _line_of(spec, "size", sline),
                        report)
        if size is not None and min(size) <= 0:
            fail(f"{where}.size: {_short(size, 80)} must be positive on every axis", _line_of(spec, "size", sline))
            size = None
        if center is None or size is None:
            return None
        if unity:
            center, size = unity_to_ros_position(center), unity_to_ros_scale(size)
        return {"box": (np.array(center), np.array(size))}
    values = []
    for key in ("radius", "height"):
        x = _number(spec[key], f"{where}.{key}", -1, _line_of(spec, key, sline), report)
        if x is not None and not x > 0:
            fail(f"{where}.{key}: {_short(x)} must be positive (m)", _line_of(spec, key, sline))
            x = None
        values.append(x)
    if center is None or None in values:
        return None
    if unity:             # Unity's Y (up) is ROS's Z: the cylinder stays vertical
        center = unity_to_ros_position(center)
    return {"cylinder": (np.array(center), values[0], values[1])}


def _number(value, name, i, line, bad):
    """A finite float from a YAML number, or None after reporting."""
    if not _is_number(value):
        bad(f"{name}: must be a number, got {_short(value)}", i, line)
        return None
    try:
        out = float(value)
    except OverflowError:
        bad(f"{name}: {_short(value)} is too large for a number", i, line)
        return None
    if not math.isfinite(out):
        bad(f"{name}: NaN or infinite value {_short(out)}", i, line)
        return None
    return out


def _numbers(value, n, name, what, i, line, bad):
    """n finite floats from a YAML list, or None after reporting."""
    if not isinstance(value, list) or len(value) != n or not all(_is_number(v) for v in value):
        bad(f"{name}: must be {what}, got {_short(value)}", i, line)
        return None
    out = []
    for v in value:
        try:
            out.append(float(v))
        except OverflowError:
            bad(f"{name}: {_short(v)} is too large for a number", i, line)
            return None
    if not all(math.isfinite(v) for v in out):
        bad(f"{name}: NaN or infinite value in {_short(out, 80)}", i, line)
        return None
    return out


def _vector(value, n, name, what, i, line, bad):
    return _numbers(value, n, f"place_pose.{name}", what, i, line, bad)


def _pose(pose, where, i, line, bad):
    """(position, unit quaternion) lists of a pose mapping {position, orientation}, or
    (None, None) after reporting; `where` names it in messages (place_pose, poses[3])."""
    if not isinstance(pose, dict):
        if where == "place_pose":
            bad("place_pose: missing; needs position [x, y, z] and orientation [x, y, z, w]", i, line)
        else:
            bad(f"{where}: must be a mapping with position [x, y, z] and orientation [x, y, z, w], got "
                f"{_short(pose)}", i, line)
        return None, None
    position = _numbers(pose.get("position"), 3, f"{where}.position", "3 numbers", i,
                        _line_of(pose, "position", line), bad)
    oline = _line_of(pose, "orientation", line)
    orientation = _numbers(pose.get("orientation"), 4, f"{where}.orientation", "4 numbers (x, y, z, w)", i,
                           oline, bad)
    if orientation is not None:
        norm = math.sqrt(sum(v * v for v in orientation))
        if not abs(norm - 1.0) <= QUATERNION_TOLERANCE:
            bad(f"{where}.orientation: quaternion {_short(orientation, 100)} has norm {norm:.4f}, not 1 "
                f"(tolerance {QUATERNION_TOLERANCE})", i, oline)
            orientation = None
        else:
            orientation = [v / norm for v in orientation]
    for key in sorted(set(pose) - {"position", "orientation"}, key=_short):
        bad(f"{where}: unknown field {_short(key)}", i, _line_of(pose, key, line))
    if position is None or orientation is None:
        return None, None
    return position, orientation


def _place_pose(pose, i, line, bad):
    """(position, unit quaternion) of a place keyframe, or (None, None) after reporting."""
    position, orientation = _pose(pose, "place_pose", i, line, bad)
    if position is None:
        return None, None
    return np.array(position), np.array(orientation)


def _direction(value, name, i, line, bad):
    """A unit vector from 3 numbers (normalised), or None after reporting."""
    v = _numbers(value, 3, name, "3 numbers [x, y, z]", i, line, bad)
    if v is None:
        return None
    norm = math.hypot(*v)
    if not norm >= MIN_DIRECTION_NORM:
        bad(f"{name}: {_short(v, 80)} has norm {norm:.3g}, too short to give a direction (at least "
            f"{MIN_DIRECTION_NORM:g})", i, line)
        return None
    return [x / norm for x in v]


def _bounded(kf, key, low_open, high, default, unit, i, line, bad):
    """kf[key] as a float in (low_open, high], the default when absent, None after reporting."""
    if key not in kf:
        return default
    at = _line_of(kf, key, line)
    v = _number(kf[key], key, i, at, bad)
    if v is not None and not low_open < v <= high:
        bad(f"{key}: {_short(v)} {unit} is out of range (more than {low_open:g}, at most {high:g})", i, at)
        return None
    return v


def _trajectory(kf, keyframe, i, line, unity, bad):
    poses, pline = kf.get("poses"), _line_of(kf, "poses", line)
    n = None
    if not isinstance(poses, list) or len(poses) < 2:
        bad(f"poses: {'missing' if 'poses' not in kf else 'got ' + _short(poses)}; needs a list of at least "
            f"2 poses {{position, orientation}} of the object (the first is where the path starts)", i, pline)
    elif len(poses) > MAX_TRAJECTORY_POSES:
        bad(f"poses: {len(poses):,} poses; a trajectory keyframe is limited to {MAX_TRAJECTORY_POSES:,} "
            f"(thin the path, or split it into several keyframes)", i, pline)
    else:
        n = len(poses)
        rows = []
        for k, (pose, at) in enumerate(zip(poses, _lines_of(poses, n, pline))):
            position, orientation = _pose(pose, f"poses[{k}]", i, at, bad)
            if position is not None and rows is not None:
                if unity:
                    position, orientation = unity_to_ros_position(position), unity_to_ros_quaternion(orientation)
                rows.append(list(position) + list(orientation))
            else:
                rows = None
        if rows is not None:
            keyframe.poses = np.array(rows, dtype=float).reshape(n, 7)
    has_speed, has_times = "speed" in kf, "times" in kf
    if has_speed and has_times:
        bad("speed and times both given; a trajectory has one of them", i, _line_of(kf, "times", line))
    elif not has_speed and not has_times:
        bad(f"needs speed (m/s along the path, at most {MAX_TRAJECTORY_SPEED:g}) or times (s, one per pose)",
            i, line)
    if has_speed:
        keyframe.speed = _bounded(kf, "speed", 0.0, MAX_TRAJECTORY_SPEED, None, "m/s", i, line, bad)
    if has_times:
        times, tline = kf["times"], _line_of(kf, "times", line)
        if not isinstance(times, list) or (n is not None and len(times) != n):
            bad(f"times: must be a list of {n if n is not None else 'as many'} numbers (s, one per pose), got "
                f"{_short(times)}", i, tline)
        else:
            values = _numbers(times, len(times), "times", "numbers (s)", i, tline, bad)
            if values is not None:
                if not values or values[0] != 0:
                    bad(f"times: the first must be 0 (the path's start), got {_short(values[:1])}", i, tline)
                elif any(b <= a for a, b in zip(values, values[1:])):
                    k = next(k for k in range(1, len(values)) if values[k] <= values[k - 1])
                    bad(f"times: must increase strictly; times[{k}] = {values[k]!r} after {values[k - 1]!r}",
                        i, tline)
                else:
                    keyframe.times = np.array(values)
    tolerance_position = [DEFAULT_POSITION_TOLERANCE] * 3
    tolerance_rotation = [DEFAULT_ROTATION_TOLERANCE] * 3
    if "tolerance" in kf:
        tol, tline = kf["tolerance"], _line_of(kf, "tolerance", line)
        if not isinstance(tol, dict):
            bad(f"tolerance: must be a mapping with position [x, y, z] (m) and/or rotation [x, y, z] "
                f"(rad or 'free'), got {_short(tol)}", i, tline)
        else:
            for key in sorted(set(tol) - {"position", "rotation"}, key=_short):
                bad(f"tolerance: unknown field {_short(key)} (position, rotation)", i, _line_of(tol, key, tline))
            if "position" in tol:
                at = _line_of(tol, "position", tline)
                v = _numbers(tol["position"], 3, "tolerance.position", "3 numbers (m, per axis of the object "
                             "frame)", i, at, bad)
                if v is not None and min(v) < 0:
                    bad(f"tolerance.position: {_short(v, 80)} has a negative value", i, at)
                    v = None
                tolerance_position = v
            if "rotation" in tol:
                at = _line_of(tol, "rotation", tline)
                v = tol["rotation"]
                if isinstance(v, list) and len(v) == 3 and all(x == "free" or _is_number(x) for x in v):
                    free = [k for k, x in enumerate(v) if x == "free"]
                    nums = _numbers([0 if x == "free" else x for x in v], 3, "tolerance.rotation",
                                    "3 numbers (rad) or 'free'", i, at, bad)
                    if nums is not None and min(nums) < 0:
                        bad(f"tolerance.rotation: {_short(v, 80)} has a negative value", i, at)
                        nums = None
                    if nums is not None:
                        for k in free:
                            nums[k] = math.inf
                    tolerance_rotation = nums
                else:
                    bad(f"tolerance.rotation: must be 3 numbers (rad, per axis of the object frame) or 'free', "
                        f"got {_short(v)}", i, at)
                    tolerance_rotation = None
    if tolerance_position is not None:
        keyframe.tolerance_position = np.array(unity_to_ros_scale(tolerance_position) if unity
                                               else tolerance_position, dtype=float)
    if tolerance_rotation is not None:
        keyframe.tolerance_rotation = np.array(unity_to_ros_scale(tolerance_rotation) if unity
                                               else tolerance_rotation, dtype=float)


def _articulate(kf, keyframe, i, line, unity, bad):
    axis, aline = kf.get("axis"), _line_of(kf, "axis", line)
    if not isinstance(axis, dict) or "point" not in axis or "direction" not in axis:
        bad(f"axis: {'missing' if 'axis' not in kf else 'got ' + _short(axis)}; needs point [x, y, z] and "
            f"direction [x, y, z] relative to the task origin", i, aline)
    else:
        for key in sorted(set(axis) - {"point", "direction"}, key=_short):
            bad(f"axis: unknown field {_short(key)} (point, direction)", i, _line_of(axis, key, aline))
        point = _numbers(axis["point"], 3, "axis.point", "3 numbers [x, y, z] (m)", i,
                         _line_of(axis, "point", aline), bad)
        direction = _direction(axis["direction"], "axis.direction", i, _line_of(axis, "direction", aline), bad)
        if point is not None:
            keyframe.axis_point = np.array(unity_to_ros_position(point) if unity else point)
        if direction is not None:
            if unity:             # a rotation axis: as a quaternion's (unity.py), the angle kept
                x, y, z = direction
                direction = (-z, x, -y)
            keyframe.axis_direction = np.array(direction, dtype=float)
    if "angle" not in kf:
        bad("angle: missing; the turn in rad (non-zero, at most 2 pi either way), right-handed about "
            "axis.direction", i, line)
    else:
        at = _line_of(kf, "angle", line)
        v = _number(kf["angle"], "angle", i, at, bad)
        if v is not None and (v == 0 or abs(v) > MAX_ARTICULATE_ANGLE):
            bad(f"angle: {_short(v)} rad; must be non-zero and at most 2 pi ({MAX_ARTICULATE_ANGLE:.6f}) "
                f"either way", i, at)
            v = None
        keyframe.angle = v
    keyframe.speed = _bounded(kf, "speed", 0.0, MAX_ARTICULATE_SPEED, DEFAULT_ARTICULATE_SPEED, "rad/s",
                              i, line, bad)


def _insert(kf, keyframe, i, line, unity, bad):
    if "direction" not in kf:
        bad("direction: missing; the insertion direction [x, y, z] relative to the task origin", i, line)
    else:
        direction = _direction(kf["direction"], "direction", i, _line_of(kf, "direction", line), bad)
        if direction is not None:
            keyframe.direction = np.array(unity_to_ros_position(direction) if unity else direction)
    if "depth" not in kf:
        bad(f"depth: missing; the insertion depth in m (more than 0, at most {MAX_INSERT_DEPTH:g})", i, line)
    else:
        keyframe.depth = _bounded(kf, "depth", 0.0, MAX_INSERT_DEPTH, None, "m", i, line, bad)
    keyframe.speed = _bounded(kf, "speed", 0.0, MAX_INSERT_SPEED, DEFAULT_INSERT_SPEED, "m/s", i, line, bad)


# -- writing -------------------------------------------------------------------------------
def uses_version_2(task):
    """Whether a Task needs version 2 to be written: rule descriptors or keyframes other than
    pick and place."""
    return bool(task.rules) or any(kf.type not in V1_KINDS for kf in task.keyframes)


def _floats(values):
    return [float(v) for v in values]


def _dump_rule(rule):
    out = {}
    if rule.type is not None:
        out["type"] = rule.type
    if rule.color is not None:
        out["color"] = rule.color
    if rule.size_min is not None or rule.size_max is not None:
        out["size"] = {k: _floats(v) for k, v in (("min", rule.size_min), ("max", rule.size_max)) if v is not None}
    if rule.region:
        if "box" in rule.region:
            center, size = rule.region["box"]
            out["region"] = {"box": {"center": _floats(center), "size": _floats(size)}}
        else:
            center, radius, height = rule.region["cylinder"]
            out["region"] = {"cylinder": {"center": _floats(center), "radius": float(radius),
                                          "height": float(height)}}
    for key in ("nearest_to", "farthest_from"):
        if getattr(rule, key) is not None:
            out[key] = _floats(getattr(rule, key))
            out["rank"] = int(rule.rank)
    return out


def dump(task):
    """MTDF YAML text of a Task (ROS frame), the inverse of parse: version 2 when the task
    uses version 2 features (or is a version 2 task), else version 1 as before."""
    v2 = uses_version_2(task) or task.version == 2
    descriptors = [{"name": d, "rule": _dump_rule(task.rules[d])} if d in task.rules else d
                   for d in task.object_descriptors]
    out = {"version": 2 if v2 else FORMAT_VERSION, "frame": "ros", "object_descriptors": descriptors,
           "keyframes": []}
    if task.name:
        out["name"] = task.name
    for kf in task.keyframes:
        entry = {"type": kf.type, "object_descriptor": kf.object}
        if kf.type == "place":
            entry["place_pose"] = {"position": [float(v) for v in kf.position],
                                   "orientation": [float(v) for v in kf.orientation]}
        elif kf.type == "trajectory":
            entry["poses"] = [{"position": _floats(row[:3]), "orientation": _floats(row[3:])} for row in kf.poses]
            if kf.times is not None:
                entry["times"] = _floats(kf.times)
            else:
                entry["speed"] = float(kf.speed)
            tolerance = {}
            if kf.tolerance_position is not None:
                tolerance["position"] = _floats(kf.tolerance_position)
            if kf.tolerance_rotation is not None:
                tolerance["rotation"] = ["free" if math.isinf(v) else float(v) for v in kf.tolerance_rotation]
            if tolerance:
                entry["tolerance"] = tolerance
        elif kf.type == "articulate":
            entry["axis"] = {"point": _floats(kf.axis_point), "direction": _floats(kf.axis_direction)}
            entry["angle"] = float(kf.angle)
            if kf.speed is not None:
                entry["speed"] = float(kf.speed)
        elif kf.type == "insert":
            entry["direction"] = _floats(kf.direction)
            entry["depth"] = float(kf.depth)
            if kf.speed is not None:
                entry["speed"] = float(kf.speed)
        out["keyframes"].append(entry)
    return yaml.safe_dump(out, sort_keys=False, default_flow_style=None)
