"""MTDF (manipulation task description format) parsing and validation.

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

from .unity import unity_to_ros_position, unity_to_ros_quaternion

FORMAT_VERSION = 1
QUATERNION_TOLERANCE = 1e-3
TOP_LEVEL_KEYS = {"version", "frame", "name", "description", "object_descriptors", "keyframes"}
KEYFRAME_KEYS = {"pick": {"type", "object_descriptor"},
                 "place": {"type", "object_descriptor", "place_pose"}}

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
    index: int
    type: str                   # "pick" or "place"
    object: str
    position: np.ndarray = None       # place pose relative to the task origin (ROS frame)
    orientation: np.ndarray = None    # quaternion x, y, z, w (unit)
    line: int = 0


@dataclass
class Task:
    object_descriptors: list
    keyframes: list
    version: int = FORMAT_VERSION
    frame: str = "ros"
    name: str = ""
    places: dict = field(default_factory=dict)   # object -> index of its last place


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


def parse(text, scene_objects=None):
    """Task from MTDF YAML text; scene_objects (ids in the planning scene), when given, must
    hold every descriptor. Raises MtdfError with every problem found."""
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
    if type(version) is not int or version != FORMAT_VERSION:
        bad(f"version: {_short(version)} is not supported (this planner reads version {FORMAT_VERSION}, "
            f"the integer)", line=_line_of(data, "version"))
    frame = data.get("frame", "ros")
    if not isinstance(frame, str) or frame not in ("ros", "unity"):
        bad(f"frame: {_short(frame)} is neither 'ros' nor 'unity'", line=_line_of(data, "frame"))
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

    descriptors = data.get("object_descriptors")
    line = _line_of(data, "object_descriptors")
    if not isinstance(descriptors, list) or not descriptors or \
            not all(isinstance(d, str) and d for d in descriptors):
        bad("object_descriptors: must be a non-empty list of object ids (strings)", line=line)
        descriptors = [d for d in descriptors if isinstance(d, str)] if isinstance(descriptors, list) else []
    else:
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
    declared = set(descriptors)

    raw = data.get("keyframes")
    if not isinstance(raw, list) or not raw:
        bad("keyframes: must be a non-empty list", line=_line_of(data, "keyframes"))
        raw = []
    item_lines = getattr(raw, "lines", None) or [0] * len(raw)

    keyframes, holding, held_since, held_line, places = [], None, -1, 0, {}
    for i, (kf, line) in enumerate(zip(raw, item_lines)):
        if not isinstance(kf, dict):
            bad("must be a mapping with type and object_descriptor", i, line)
            continue
        kind = kf.get("type")
        if not isinstance(kind, str) or kind not in KEYFRAME_KEYS:
            bad(f"type: unknown keyframe type {_short(kind)} (pick or place)", i, _line_of(kf, "type", line))
            continue
        for key in sorted(set(kf) - KEYFRAME_KEYS[kind], key=_short):
            bad(f"unknown field {_short(key)} for a {kind} keyframe", i, _line_of(kf, key, line))
        obj = kf.get("object_descriptor")
        if not isinstance(obj, str) or not obj:
            bad("object_descriptor: missing or not a string", i, line)
            continue
        if obj not in declared:
            bad(f"object_descriptor: {_short(obj)} is not declared in object_descriptors", i,
                _line_of(kf, "object_descriptor", line))
        keyframe = Keyframe(i, kind, obj, line=line)
        if kind == "pick":
            if holding is not None and holding != obj:
                bad(f"picks {_short(obj)} while still holding {_short(holding)} (picked at keyframe "
                    f"{held_since})", i, line)
            elif holding == obj:
                bad(f"picks {_short(obj)} again: it is already held since keyframe {held_since}", i, line)
            holding, held_since, held_line = obj, i, line
        else:
            if holding != obj:
                why = f"holding {_short(holding)}" if holding else "holding nothing"
                bad(f"places {_short(obj)} without a preceding pick of it ({why})", i, line)
            holding = None
            keyframe.position, keyframe.orientation = _place_pose(
                kf.get("place_pose"), i, _line_of(kf, "place_pose", line), bad)
            places[obj] = i
            if keyframe.position is not None and frame == "unity":
                keyframe.position = np.array(unity_to_ros_position(keyframe.position))
                keyframe.orientation = np.array(unity_to_ros_quaternion(keyframe.orientation))
        keyframes.append(keyframe)
    if holding is not None:
        bad(f"the task ends while {_short(holding)} (picked at keyframe {held_since}) is still held",
            held_since, held_line)
    if problems:
        _refuse(problems, unlisted[0])
    return Task(list(descriptors), keyframes, version, frame, name, places)


def _vector(value, n, name, what, i, line, bad):
    """n finite floats from a YAML list, or None after reporting."""
    if not isinstance(value, list) or len(value) != n or not all(_is_number(v) for v in value):
        bad(f"place_pose.{name}: must be {what}, got {_short(value)}", i, line)
        return None
    out = []
    for v in value:
        try:
            out.append(float(v))
        except OverflowError:
            bad(f"place_pose.{name}: {_short(v)} is too large for a number", i, line)
            return None
    if not all(math.isfinite(v) for v in out):
        bad(f"place_pose.{name}: NaN or infinite value in {_short(out, 80)}", i, line)
        return None
    return out


def _place_pose(pose, i, line, bad):
    """(position, unit quaternion) of a place keyframe, or (None, None) after reporting."""
    if not isinstance(pose, dict):
        bad("place_pose: missing; needs position [x, y, z] and orientation [x, y, z, w]", i, line)
        return None, None
    position = _vector(pose.get("position"), 3, "position", "3 numbers", i,
                       _line_of(pose, "position", line), bad)
    oline = _line_of(pose, "orientation", line)
    orientation = _vector(pose.get("orientation"), 4, "orientation", "4 numbers (x, y, z, w)", i, oline, bad)
    if orientation is not None:
        norm = math.sqrt(sum(v * v for v in orientation))
        if not abs(norm - 1.0) <= QUATERNION_TOLERANCE:
            bad(f"place_pose.orientation: quaternion {_short(orientation, 100)} has norm {norm:.4f}, not 1 "
                f"(tolerance {QUATERNION_TOLERANCE})", i, oline)
            orientation = None
        else:
            orientation = [v / norm for v in orientation]
    for key in sorted(set(pose) - {"position", "orientation"}, key=_short):
        bad(f"place_pose: unknown field {_short(key)}", i, _line_of(pose, key, line))
    if position is None or orientation is None:
        return None, None
    return np.array(position), np.array(orientation)


def dump(task):
    """MTDF YAML text of a Task (ROS frame), the inverse of parse."""
    out = {"version": FORMAT_VERSION, "frame": "ros", "object_descriptors": list(task.object_descriptors),
           "keyframes": []}
    if task.name:
        out["name"] = task.name
    for kf in task.keyframes:
        entry = {"type": kf.type, "object_descriptor": kf.object}
        if kf.type == "place":
            entry["place_pose"] = {"position": [float(v) for v in kf.position],
                                   "orientation": [float(v) for v in kf.orientation]}
        out["keyframes"].append(entry)
    return yaml.safe_dump(out, sort_keys=False, default_flow_style=None)
