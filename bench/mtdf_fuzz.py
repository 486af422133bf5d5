"""MTDF reader under hostile input: generated documents through `mtdf.parse`, each checked
for what it must never do (crash, take a second, write a long message, accept a document
that YAML reads differently).

  python bench/mtdf_fuzz.py --n 10000 --seed 1

The generators are shared with tests/test_mtdf_fuzz.py (which drives them from Hypothesis).
Inputs come from valid MTDF documents, version 1 and version 2 (rule descriptors and every
keyframe kind), mutated with their structure in mind (types swapped, keys duplicated, deep
nesting, anchors and alias bombs, huge numbers, odd strings, tags, truncation, random character
edits, and version 2's own: kinds swapped, fields dropped or out of range, holding broken,
rules contradictory, trajectories at the pose limit) and from raw text and bytes.

An input counts as *silently changed* when the reader accepts it and the task differs from
an independent reading of the same text by `yaml.safe_load` (PyYAML's own parser): the
keyframes, types, objects, numbers (Unity frame converted, quaternions and directions
normalised, defaults filled in, as in docs/mtdf.md), rules, frame, version and name.
"""
import argparse
import datetime
import math
import random
import re
import sys
import time
import traceback
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
USECASE = REPO / "tests/data/usecase_task.mtdf.yaml"
FORMAT_V2 = REPO / "tests/data/format_v2.mtdf.yaml"
SLOW_S = 1.0

from lfd_task_planner import mtdf  # noqa: E402


# -- valid documents -----------------------------------------------------------------------
def _bases():
    usecase = USECASE.read_text()
    task = mtdf.parse(usecase)
    dumped = mtdf.dump(task)
    data = yaml.safe_load(usecase)
    block = yaml.safe_dump(data, sort_keys=False, default_flow_style=False)
    small = ("version: 1\nframe: ros\nname: one box\nobject_descriptors: [a, b]\nkeyframes:\n"
             "- {type: pick, object_descriptor: a}\n"
             "- {type: place, object_descriptor: a, place_pose: {position: [0.1, 0.2, 0.3], "
             "orientation: [0, 0, 0, 1]}}\n")
    aliased = ("# orientations shared through an anchor\nobject_descriptors: [a, b]\nkeyframes:\n"
               "- {type: pick, object_descriptor: a}\n"
               "- {type: place, object_descriptor: a, place_pose: {position: [0.1, 0.2, 0.3], "
               "orientation: &up [0, 0, 0, 1]}}\n"
               "- {type: pick, object_descriptor: b}\n"
               "- {type: place, object_descriptor: b, place_pose: {position: [0.1, -0.2, 0.3], "
               "orientation: *up}}\n")
    recorded = ("# Recorded by lfd_bridge 2025-01-01T00:00:00Z: 2 keyframes\nversion: 1\nframe: ros\n"
                "name: 'box: left'\ndescription: \"moved \\u00e9 box\"\nobject_descriptors:\n- box\n"
                "keyframes:\n- {type: pick, object_descriptor: box}\n"
                "- {type: place, object_descriptor: box, place_pose: {position: [0.5, 0.0, 0.02], "
                "orientation: [0.0, 0.0, 0.7071068, 0.7071068]}}\n")
    v2 = FORMAT_V2.read_text()
    v2_dumped = mtdf.dump(mtdf.parse(v2))
    v2_block = yaml.safe_dump(yaml.safe_load(v2), sort_keys=False, default_flow_style=False)
    v2_small = ("version: 2\nobject_descriptors:\n- a\n- name: r\n  rule: {color: red, nearest_to: [0, 0, 0], "
                "rank: 1}\nkeyframes:\n- {type: pick, object_descriptor: r}\n"
                "- {type: trajectory, object_descriptor: r, poses: [{position: [0.1, 0, 0.2], orientation: "
                "[0, 0, 0, 1]}, {position: [0.2, 0, 0.2], orientation: [0, 0, 0, 1]}], speed: 0.05}\n"
                "- {type: release, object_descriptor: r}\n- {type: pick, object_descriptor: a}\n"
                "- {type: insert, object_descriptor: a, direction: [0, 0, -2], depth: 0.02}\n"
                "- {type: release, object_descriptor: a}\n")
    v2_unity = ("version: 2\nframe: unity\nname: valve and glue (Unity)\nobject_descriptors:\n"
                "- name: valve\n  rule: {type: valve_handle, region: {box: {center: [0.1, 0.2, 0.3], "
                "size: [0.2, 0.4, 0.6]}}}\n"
                "- name: gun\n  rule: {type: glue_gun, size: {min: [0.02, 0.1, 0.02]}, region: {cylinder: "
                "{center: [0, 0.1, 0.5], radius: 0.3, height: 0.2}}, farthest_from: [1, 2, 3]}\n"
                "keyframes:\n- {type: pick, object_descriptor: valve}\n"
                "- {type: articulate, object_descriptor: valve, axis: {point: [0.1, 0.2, 0.3], "
                "direction: [0, 1, 0]}, angle: -1.5707963267948966}\n"
                "- {type: release, object_descriptor: valve}\n- {type: pick, object_descriptor: gun}\n"
                "- type: trajectory\n  object_descriptor: gun\n  poses:\n"
                "  - {position: [0.1, 0.2, 0.3], orientation: [0, 0.7071068, 0, 0.7071068]}\n"
                "  - {position: [0.2, 0.2, 0.3], orientation: [0, 0.7071068, 0, 0.7071068]}\n"
                "  - {position: [0.2, 0.2, 0.4], orientation: [0, 0.7071068, 0, 0.7071068]}\n"
                "  times: [0, 2, 4.5]\n  tolerance: {position: [0.002, 0.001, 0.003], rotation: [free, 0.02, 0.1]}\n"
                "- {type: place, object_descriptor: gun, place_pose: {position: [0, 0, 0.5], "
                "orientation: [0, 0, 0, 1]}}\n")
    return [usecase, dumped, block, small, aliased, recorded, v2, v2_dumped, v2_block, v2_small, v2_unity]


BASES = _bases()

KEYS = ["version", "frame", "name", "description", "object_descriptors", "keyframes", "type",
        "object_descriptor", "place_pose", "position", "orientation",
        # version 2
        "poses", "speed", "times", "tolerance", "rotation", "axis", "point", "direction", "angle", "depth",
        "rule", "color", "size", "min", "max", "region", "box", "cylinder", "center", "radius", "height",
        "nearest_to", "farthest_from", "rank"]
_KEY_RE = re.compile(r"\b(" + "|".join(KEYS) + r"): ")
_VALUE_RE = re.compile(r"(?<=: )[^,\]\}\n\[\{]+|(?<=\[)[^,\]\n\[]+|(?<=, )[^,\]\}\n\[\{:]+")

ODD_VALUES = [
    "[pick]", "{pick: 1}", "[]", "{}", "null", "~", "", "true", "no", "1.0", "'1'", '"1"', "01", "0x1",
    "+1", "1_0", "1" + "0" * 400, "-" + "9" * 400, "1e400", "-1e400", ".inf", "-.inf", ".nan", ".NaN",
    "0x" + "f" * 300, "0b101", "0o17", "1:30:00", "190:20:30.15", "2001-12-14", "2001-12-14t21:59:43.10-05:00",
    "2001-13-45", "!!binary aGVsbG8=", "!!binary ###", "!!set {a, b}", "!!omap [a: 1]", "!!pairs [a: 1]",
    "!!python/object:os.system x", "!!python/name:os.system", "!foo bar", "! 1", "!!int x", "!!int '7'",
    "!!float y", "!!float '2'", "!!bool maybe", "!!timestamp z", "!!null x", "!!str 1", "!!str [a]",
    "!!map [a]", "!!seq {a: 1}", "!<tag:yaml.org,2002:str> 1", "=", "<<", '"\\ud800"', '"\\udfff x"',
    '"a\\ud83d\\ude00"', '"\\U0010ffff"', '"\\U00110000"', '"\\x00"', '"\\0\\a\\e"', "'it''s'", '"tab\\tq"',
    "&x 1", "*x", "*undefined", "|\n  block\n", ">\n  folded\n", "a: b", "- a", "? a", "#c", "'unclosed",
    '"unclosed', "[unclosed", "{unclosed", "@", "`", "%", "\t1", "pick ", " pick", "PICK", "ros ", "unity",
    "0.0", "-0.0", "1e-320", "4.9e-324", "1.7976931348623157e308", str(2 ** 1024), "0x" + "1" + "0" * 256,
    "'\u00e9'", "'\u202e'", "'\U0001F600'", "'\ufeff'", '"\\N"', '"\\_"', '"\\L\\P"',
]


def _long_string(rng):
    n = rng.choice([255, 256, 257, 1000, 4096, 4097, 100_000, 1_048_576, 10_000_000])
    return rng.choice(["n", "é", "\U0001F600", "ab "]) * n


def _odd_value(rng):
    r = rng.random()
    if r < 0.7:
        return rng.choice(ODD_VALUES)
    if r < 0.8:
        return _long_string(rng)[:rng.choice([300, 5000, 2_000_000])]
    if r < 0.9:
        n = rng.choice([1, 30, 31, 32, 33, 100, 500, 5000])
        return rng.choice(["[" * n + "]" * n, "{a: " * n + "1" + "}" * n, "[" * n + "1" + "]" * n])
    digits = rng.choice([17, 309, 310, 400, 4096, 4300, 5000])
    return rng.choice(["", "-"]) + "1" * digits + rng.choice(["", ".5", "e5", ".0e-400"])


def _random_text(rng, n):
    alphabet = "abc -:?[]{},#&*!|>'\"%@`\\\t\r\n 01.e+~<="
    out = []
    for _ in range(n):
        r = rng.random()
        if r < 0.75:
            out.append(rng.choice(alphabet))
        elif r < 0.9:
            out.append(chr(rng.randint(0x80, 0xFFFF)))
        else:
            out.append(chr(rng.randint(0, 0x10FFFF)))
    return "".join(out)


# -- mutations of text ---------------------------------------------------------------------
def _replace_value(rng, text, new=None):
    spans = [m.span() for m in _VALUE_RE.finditer(text)]
    if not spans:
        return text + (new or _odd_value(rng))
    a, b = rng.choice(spans)
    return text[:a] + (new if new is not None else _odd_value(rng)) + text[b:]


def m_value(rng, text):
    return _replace_value(rng, text)


def m_type_swap(rng, text):
    field = rng.choice(["type", "object_descriptor", "frame", "version", "name", "position", "orientation",
                        "place_pose", "keyframes", "object_descriptors", "poses", "speed", "times", "tolerance",
                        "rotation", "axis", "point", "direction", "angle", "depth", "rule", "color", "size",
                        "region", "box", "cylinder", "center", "radius", "nearest_to", "rank"])
    new = rng.choice(["[pick]", "{type: pick}", "[place]", "1", "true", "null", "[[1]]", "{a: [1, 2]}",
                      "[0.1, 0.2, 0.3]", "[0, 0, 0, 1]", "pick", "place", "unity", "ros", "1", "[a, b]",
                      "trajectory", "articulate", "insert", "release", "2", "0", "-1", "free", "[free, 1, 2]",
                      "{min: [1, 1, 1]}", "red", "{box: {center: [0, 0, 0], size: [1, 1, 1]}}", "{color: red}"])
    hits = [m.end() for m in re.finditer(r"\b" + field + r": ", text)]
    if not hits:
        return text
    at = rng.choice(hits)
    end = at
    depth = 0
    while end < len(text):                  # the value: to the next , } or end of line at depth 0
        ch = text[end]
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            if depth == 0:
                break
            depth -= 1
        elif (ch == "," and depth == 0) or ch == "\n":
            break
        end += 1
    return text[:at] + new + text[end:]


def m_duplicate_key(rng, text):
    """A key given twice: a whole line again (top level or a keyframe), or a pair inside a flow
    mapping, or a block-style line at the same indentation."""
    r = rng.random()
    lines = text.splitlines(keepends=True)
    if r < 0.35 and lines:
        i = rng.randrange(len(lines))
        j = rng.randrange(len(lines) + 1)
        lines.insert(j, lines[i] if lines[i].endswith("\n") else lines[i] + "\n")
        return "".join(lines)
    hits = list(_KEY_RE.finditer(text))
    if not hits:
        return text
    m = rng.choice(hits)
    key = m.group(1)
    value = rng.choice(["pick", "place", "a", "blue_box", "ros", "unity", "1", "[0, 0, 0]", "[0, 0, 0, 1]",
                        "{position: [0, 0, 0], orientation: [0, 0, 0, 1]}", "[a]"])
    line_start = text.rfind("\n", 0, m.start()) + 1
    if "{" in text[line_start:m.start()]:
        return text[:m.start()] + f"{key}: {value}, " + text[m.start():]
    indent = text[line_start:m.start()]
    indent = re.sub(r"[^ ]", " ", indent)
    return text[:line_start] + f"{indent}{key}: {value}\n" + text[line_start:]


def m_duplicate_block(rng, text):
    """A second keyframes / object_descriptors / frame block at the end (YAML's last wins)."""
    extra = rng.choice([
        "keyframes:\n- {type: pick, object_descriptor: a}\n- {type: place, object_descriptor: a, "
        "place_pose: {position: [1, 2, 3], orientation: [0, 0, 0, 1]}}\n",
        "frame: unity\n", "frame: ros\n", "version: 1\n", "name: other\n", "object_descriptors: [a]\n",
        "description: again\n"])
    return text + ("" if text.endswith("\n") else "\n") + extra


def m_deep(rng, text):
    n = rng.choice([31, 32, 33, 64, 500, 1000, 20000])
    r = rng.random()
    if r < 0.4:
        new = "[" * n + "]" * n
    elif r < 0.7:
        new = "{a: " * n + "1" + "}" * n
    else:
        new = "\n" + "".join("  " * (i + 1) + "-\n" for i in range(min(n, 3000)))
    return _replace_value(rng, text, new)


def m_alias_bomb(rng, text):
    levels, width = rng.choice([(9, 9), (5, 10), (3, 30), (2, 200), (20, 2)])
    lines = ['bomb0: &b0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, levels):
        lines.append(f"bomb{i}: &b{i} [" + ", ".join([f"*b{i - 1}"] * width) + "]")
    target = rng.choice(["version", "frame", "name", "position", "orientation", "type", "object_descriptor",
                         "keyframes", "object_descriptors", "place_pose", "poses", "times", "rule", "axis"])
    bomb = f"*b{levels - 1}"
    body = re.sub(r"\b" + target + r": (\[[^\]]*\]|[^,}\n]+)", lambda m: f"{target}: {bomb}", text, count=1)
    where = rng.choice(["top", "description"])
    head = "\n".join(lines) + "\n" if where == "top" else \
        "description: [" + ", ".join(ln.split(": ", 1)[1] for ln in lines) + "]\n"
    return head + body


def m_anchor(rng, text):
    """Anchors and aliases put on existing values: valid reuse, undefined, duplicate or
    recursive anchors."""
    spans = [m.span() for m in _VALUE_RE.finditer(text)]
    if len(spans) < 2:
        return text
    (a1, b1), (a2, b2) = sorted(rng.sample(spans, 2))
    r = rng.random()
    if r < 0.5:                             # &x on one value, *x in place of a later one
        return text[:a1] + "&x " + text[a1:a2] + "*x" + text[b2:]
    if r < 0.7:
        return text[:a2] + "*nowhere" + text[b2:]
    if r < 0.85:
        return text[:a1] + "&x " + text[a1:a2] + "&x " + text[a2:]
    return "root: &r [*r]\n" + text


def m_number(rng, text):
    numbers = [m.span() for m in re.finditer(r"-?\d+\.?\d*", text)]
    if not numbers:
        return text
    a, b = rng.choice(numbers)
    digits = rng.choice([1, 16, 17, 308, 309, 400, 1000, 4000, 4096, 4097, 4300, 5000])
    new = rng.choice([
        "1" * digits, "-" + "9" * digits, "1e" + str(digits), "-1e" + str(digits), "0." + "0" * digits + "1",
        ".inf", "-.inf", ".nan", "0x" + "f" * min(digits, 4094), "0b" + "1" * min(digits, 4094), "1_000_000",
        "1:" * min(digits, 500) + "1", "1e-400", "true", "~", "2001-01-01", "0o777", "+.5", "1.", "-0"])
    return text[:a] + new + text[b:]


def m_string(rng, text):
    choice = rng.random()
    if choice < 0.3:
        new = _long_string(rng)
    elif choice < 0.6:
        new = rng.choice(['"\\ud800"', '"x\\udc00y"', '"\\ud83d\\ude00"', '"\\U00110000"', '"\\U0010FFFF"',
                          '"\\x00"', '"\\u202e"', "'\u202e'", "'\ufeff'", '"\\t"', "' lead'", "'trail '",
                          '"a\\nb"', "'#'", "':'", "'- a'", "''", '""', "'\U0001F600'", "\u00e9"])
    else:
        new = "'" + _random_text(rng, rng.randint(0, 40)).replace("'", "''") + "'"
    target = rng.choice(["name", "object_descriptor", "description", "type", "frame", "descriptor"])
    if target == "descriptor":
        hits = [m.span(1) for m in re.finditer(r"^- (\w+)$", text, re.M)]
        if hits:
            a, b = rng.choice(hits)
            return text[:a] + new + text[b:]
    hits = [m.span(1) for m in re.finditer(r"\b" + target + r": ([^,}\n]*)", text)]
    if not hits:
        return text + f"\n{target}: {new}\n"
    a, b = rng.choice(hits)
    return text[:a] + new + text[b:]


def m_tag(rng, text):
    tag = rng.choice(["!!str ", "!!int ", "!!float ", "!!bool ", "!!null ", "!!binary ", "!!timestamp ",
                      "!!set ", "!!omap ", "!!pairs ", "!!seq ", "!!map ", "!!merge ", "!!value ",
                      "!!python/object:os.system ", "!!python/tuple ", "!foo ", "! ",
                      "!<tag:yaml.org,2002:str> ", "!<!> ", "!!" + "t" * 5000 + " "])
    spans = [m.start() for m in _VALUE_RE.finditer(text)] + [m.end() for m in _KEY_RE.finditer(text)]
    if not spans:
        return tag + text
    at = rng.choice(spans)
    return text[:at] + tag + text[at:]


def m_merge(rng, text):
    hits = [m.end() for m in re.finditer(r"- \{ ?", text)]
    if not hits:
        return "<<: {version: 1}\n" + text
    at = rng.choice(hits)
    new = rng.choice(["<<: {type: pick}, ", "<<: {extra: 1}, ", "<<: [{a: 1}, {b: 2}], ", "<<: 1, ",
                      "!!merge <<: {type: pick}, ", "'<<': {type: pick}, "])
    return text[:at] + new + text[at:]


def m_edit(rng, text):
    """A few random characters inserted, deleted or replaced."""
    chars = list(text)
    for _ in range(rng.randint(1, 6)):
        at = rng.randint(0, len(chars))
        r = rng.random()
        if r < 0.4:
            chars.insert(at, _random_text(rng, 1))
        elif r < 0.7 and chars:
            del chars[min(at, len(chars) - 1)]
        elif chars:
            chars[min(at, len(chars) - 1)] = _random_text(rng, 1)
    return "".join(chars)


def m_truncate(rng, text):
    return text[:rng.randint(0, len(text))]


def m_lines(rng, text):
    """Line-level: swap, drop or re-indent lines; other line breaks; a BOM; more documents."""
    lines = text.splitlines(keepends=True)
    r = rng.random()
    if r < 0.2 and len(lines) > 1:
        i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
        lines[i], lines[j] = lines[j], lines[i]
    elif r < 0.35 and lines:
        del lines[rng.randrange(len(lines))]
    elif r < 0.5 and lines:
        i = rng.randrange(len(lines))
        lines[i] = rng.choice([" ", "  ", "\t", "    "]) + lines[i]
    elif r < 0.65:
        return text.replace("\n", rng.choice(["\r\n", "\r", "\x85", "\u2028", "\n\n"]))
    elif r < 0.75:
        return "\ufeff" + text
    elif r < 0.9:
        return text + rng.choice(["---\n", "...\n", "---\na: 1\n", "--- |\n  x\n", "%YAML 1.1\n---\n"])
    else:
        return rng.choice(["%YAML 1.1\n---\n", "%TAG !e! tag:example.com,2000:\n---\n", "--- !!map\n",
                           "--- !!seq\n"]) + text
    return "".join(lines)


def _equivalent_number(rng, token):
    """Another spelling of a number (often the same value for YAML 1.1, sometimes not:
    "08" is text, "1_0" is ten, "0.5340" is still 0.534)."""
    if "." in token or "e" in token.lower():
        return rng.choice([f"{float(token):e}", "+" + token.lstrip("+"), token + "0", f"!!float {token}",
                           f"{float(token)!r}", token.replace(".", "._", 1), f"'{token}'"])
    v = int(token)
    return rng.choice([hex(v) if v >= 0 else "-" + hex(-v), f"+{v}" if v >= 0 else str(v), f"{v}.0",
                       f"!!int {v}", f"0o{v:o}" if v >= 0 else str(v), f"0{v}" if v >= 0 else str(v),
                       f"{v}_", f"!!float {v}", f"0b{v:b}" if v >= 0 else str(v), f"{v}e0", f'"{v}"'])


def m_rewrite(rng, text):
    """Spellings that YAML may read as the same document: numbers in other notations,
    quoted or tagged words, comments, spacing, JSON-style pairs, document markers."""
    r = rng.random()
    if r < 0.35:
        numbers = [m for m in re.finditer(r"(?<![\w.])-?\d+(?:\.\d+)?(?![\w.])", text)]
        for m in rng.sample(numbers, min(len(numbers), rng.randint(1, 3)))[::-1] if numbers else []:
            text = text[:m.start()] + _equivalent_number(rng, m.group()) + text[m.end():]
        return text
    if r < 0.6:
        words = [m for m in re.finditer(r"(?<=: )(pick|place|trajectory|articulate|insert|release|free|red|"
                                        r"ros|unity|[a-z]+_box|[ab])\b", text)]
        if not words:
            return text
        m = rng.choice(words)
        w = m.group()
        new = rng.choice([f"'{w}'", f'"{w}"', f"!!str {w}", f"! {w}", f"!<tag:yaml.org,2002:str> {w}",
                          f'"{w[0]}\\x{ord(w[1]):02x}{w[2:]}"' if len(w) > 1 else f"'{w}'",
                          f"&w{rng.randint(0, 9)} {w}",
                          f"{w} #c", f"'{w} '", f"{w.upper()}", f'"{w}\\0"'])
        return text[:m.start()] + new + text[m.end():]
    if r < 0.7:
        return re.sub(r"\n", lambda m: rng.choice(["\n", " # note\n", "\n# line\n", "\n\n"]), text)
    if r < 0.8:
        return re.sub(r"(\w+): ", lambda m: rng.choice([f"{m.group(1)}: ", f"{m.group(1)} : ", f'"{m.group(1)}": ',
                                                        f'"{m.group(1)}":', f"'{m.group(1)}': ", f"? {m.group(1)} : "]),
                      text, count=rng.randint(1, 20))
    if r < 0.85:
        return (rng.choice(["--- ", "---\n", "--- # x\n", "%YAML 1.1\n--- "]) + text
                + rng.choice(["", "...\n", "\n...\n"]))
    if r < 0.93:                            # a block scalar or a folded multi-line value at the top level
        lines = [rng.choice(["text", "  more", "", "a\tb", "# not a comment", " x ", "\t", "key: v", "- item"])
                 for _ in range(rng.randint(0, 4))]
        indent = rng.choice(["  ", " ", "    "])
        header = rng.choice(["|", ">", "|-", ">+", "|2", "| # c", ">\t# c"])
        if rng.random() < 0.7:
            value = header + "\n" + "".join(indent + ln + "\n" for ln in lines)
        else:
            value = rng.choice(["plain", "'quoted", '"double']) + "".join("\n" + indent + ln for ln in lines) + \
                rng.choice(["", "'", '"']) + "\n"
        field = rng.choice(["name", "description"])
        body = re.sub(r"(?m)^(name|description): .*\n", "", text)
        return body + ("" if body.endswith("\n") else "\n") + f"{field}: {value}"
    return re.sub(r", ", lambda m: rng.choice([", ", ",", " , ", ",\n  "]), text)


# -- mutations of data ---------------------------------------------------------------------
def _odd_data(rng):
    return rng.choice([
        [], {}, ["pick"], {"pick": 1}, None, True, False, 0, 1, -1, 1.0, 10 ** 400, -(10 ** 400), 2 ** 1024,
        float("inf"), float("-inf"), float("nan"), 1e308, 5e-324, "", " ", "pick", "place", "ros", "unity",
        "1", "\ud800", "a\x00b", "\u202e", "x" * 300, "y" * 5000, b"bytes", datetime.date(2001, 1, 1),
        [0.1, 0.2], [0.1, 0.2, 0.3], [0, 0, 0, 1], [0, 0, 0, 2], [[1, 2, 3]], {"position": [0, 0, 0]},
        {"a": {"b": {"c": [1, [2, [3]]]}}}, [None] * 5, list(range(50))])


def m_data(rng, text):
    """Parse a valid document, change one place in its data (replace, delete, add a key, swap
    two values), write it again in some style."""
    try:
        data = yaml.safe_load(text)
    except Exception:                        # noqa: BLE001 - an earlier mutation broke it: keep the text
        return text
    if not isinstance(data, (dict, list)):
        return text
    slots, todo = [], [data]
    while todo:
        c = todo.pop()
        for k in (list(c) if isinstance(c, dict) else range(len(c))):
            slots.append((c, k))
            if isinstance(c[k], (dict, list)) and len(slots) < 500:
                todo.append(c[k])
    if not slots:
        return text
    for _ in range(rng.randint(1, 3)):
        c, k = rng.choice(slots)
        r = rng.random()
        try:
            if r < 0.55:
                c[k] = _odd_data(rng)
            elif r < 0.7:
                del c[k]
            elif r < 0.85 and isinstance(c, dict):
                c[rng.choice(KEYS + ["extra", 1, None, True])] = _odd_data(rng)
            else:
                c2, k2 = rng.choice(slots)
                c[k], c2[k2] = c2[k2], c[k]
        except (KeyError, IndexError, TypeError):
            pass
    try:
        return yaml.safe_dump(data, sort_keys=rng.random() < 0.3, allow_unicode=rng.random() < 0.5,
                              default_flow_style=rng.choice([None, True, False]),
                              width=rng.choice([80, 10 ** 6]))
    except Exception:                        # noqa: BLE001 - e.g. a structure the emitter refuses
        return text


# -- version 2 -----------------------------------------------------------------------------
_POSE = {"position": [0.3, 0.0, 0.1], "orientation": [0.0, 0.0, 0.0, 1.0]}
_BAD_NUMBERS = [0, -0.0, -1, 1e-320, 3, 7, 1e300, 10 ** 400, float("nan"), float("inf"), True, "1", None, [1]]


def _v2_edit(rng, data):
    """One change to a version 2 document's data, aimed at what version 2 adds: its values
    near and beyond their limits, fields dropped or doubled, kinds swapped, holding broken,
    rules contradictory. Some changes keep the document valid."""
    kfs = data.get("keyframes") if isinstance(data.get("keyframes"), list) else []
    kfs = [k for k in kfs if isinstance(k, dict)]
    rules = [d["rule"] for d in data.get("object_descriptors") or [] if isinstance(d, dict)
             and isinstance(d.get("rule"), dict)] if isinstance(data.get("object_descriptors"), list) else []
    of = {kind: [k for k in kfs if k.get("type") == kind] for kind in mtdf.KINDS}
    r = rng.random()
    if r < 0.06:
        data["version"] = rng.choice([1, 1, 3, "2", 2.0, True])
    elif r < 0.1:
        data["frame"] = rng.choice(["unity", "ros"])
    elif r < 0.2 and kfs:                                   # kinds swapped, fields dropped or added
        k = rng.choice(kfs)
        choice = rng.random()
        if choice < 0.4:
            k["type"] = rng.choice(mtdf.KINDS + ("Trajectory", "path", "turn"))
        elif choice < 0.7 and len(k) > 2:
            del k[rng.choice([key for key in k if key != "type"] or ["type"])]
        else:
            key = rng.choice(["poses", "speed", "times", "tolerance", "axis", "angle", "direction", "depth",
                              "place_pose"])
            k[key] = rng.choice([[_POSE, _POSE], 0.05, [0, 1], {"position": [0, 0, 0]}, 1.0, [0, 0, 1],
                                 {"point": [0, 0, 0], "direction": [1, 0, 0]}, _POSE])
    elif r < 0.3 and kfs:                                   # holding broken, or moved around
        i = rng.randrange(len(data["keyframes"]))
        choice = rng.random()
        if choice < 0.5:
            del data["keyframes"][i]
        elif choice < 0.8:
            j = rng.randrange(len(data["keyframes"]))
            data["keyframes"][i], data["keyframes"][j] = data["keyframes"][j], data["keyframes"][i]
        else:
            data["keyframes"].insert(i, dict(rng.choice(kfs)))
    elif r < 0.5 and of["trajectory"]:
        k = rng.choice(of["trajectory"])
        poses = k.get("poses") if isinstance(k.get("poses"), list) else [_POSE, _POSE]
        choice = rng.random()
        if choice < 0.15:                                   # at and over the pose limit (rarely: slow to dump)
            n = rng.choice([1, 2, mtdf.MAX_TRAJECTORY_POSES, mtdf.MAX_TRAJECTORY_POSES + 1])
            k["poses"] = [{"position": [0.3 + 1e-4 * j, 0.0, 0.1], "orientation": [0.0, 0.0, 0.0, 1.0]}
                          for j in range(n)] if n <= 2 or rng.random() < 0.2 else poses[:1]
            k.pop("times", None)
            k["speed"] = 0.05
        elif choice < 0.3 and poses:
            pose = dict(rng.choice(poses)) if isinstance(poses[0], dict) else {}
            pose["orientation"] = rng.choice([[0, 0, 0, 1.0009], [0, 0, 0, 1.002], [0, 0, 0, 0], [0.5] * 4,
                                              [0, 0, 1], [1, 1, 1, 1], [0.0, 0.0, 0.7071068, 0.7071068]])
            poses[rng.randrange(len(poses))] = pose
            k["poses"] = poses
        elif choice < 0.5:
            k.pop("times", None)
            k["speed"] = rng.choice([0.05, 2.0, 2.0000001, 1e-9] + _BAD_NUMBERS)
        elif choice < 0.7:
            n = len(poses)
            k.pop("speed", None) if rng.random() < 0.8 else None
            k["times"] = rng.choice([[float(j) for j in range(n)], [0.5 * j * j for j in range(n)],
                                     [1.0 + j for j in range(n)], [0.0] * n, list(range(n))[::-1],
                                     list(range(n + 1)), [0, 1e-300] + list(range(2, n)),
                                     [0, float("nan")] + list(range(2, n))])
        else:
            k["tolerance"] = rng.choice([
                {"position": [0.001, 0.001, 0.001], "rotation": [0.01, 0.01, "free"]},
                {"rotation": ["free", "free", "free"]}, {"position": [0, 0, 0]}, {"position": [-1, 0, 0]},
                {"rotation": ["FREE", 0, 0]}, {"rotation": ["free", 0, -0.1]}, {"extra": 1}, [0.001] * 3,
                {"position": [0.001, 0.002, 0.003], "rotation": [0.1, 0.2, 0.3]}])
    elif r < 0.6 and of["articulate"]:
        k = rng.choice(of["articulate"])
        choice = rng.random()
        if choice < 0.4:
            k["angle"] = rng.choice([math.pi / 2, -math.pi, 2 * math.pi, -2 * math.pi, 2 * math.pi + 1e-9, 1e-300]
                                    + _BAD_NUMBERS)
        elif choice < 0.7:
            k["axis"] = {"point": rng.choice([[0, 0, 0], [0.1, 0.2], [1e300, 0, 0]]),
                         "direction": rng.choice([[0, 0, 1], [0, 0, 2], [0, 0, 0], [0, 0, 1e-7], [0, 0, 1e-5],
                                                  [1e200, 1e200, 1e200], [5e-324, 0, 0], [1, 1]])}
        else:
            k["speed"] = rng.choice([0.5, 2 * math.pi, 7.0] + _BAD_NUMBERS)
    elif r < 0.7 and of["insert"]:
        k = rng.choice(of["insert"])
        key, values = rng.choice([("direction", [[0, 0, -1], [0, 0, 0], [1e-7, 0, 0], [3, 4, 0], [0, 0]]),
                                  ("depth", [0.03, 0.5, 0.5000001] + _BAD_NUMBERS),
                                  ("speed", [0.01, 0.1, 0.11] + _BAD_NUMBERS)])
        k[key] = rng.choice(values)
    elif rules:                                             # rules contradictory, or still fine
        rule = rng.choice(rules)
        key, values = rng.choice([
            ("type", ["box", "", 1, None, "x" * 300]),
            ("color", list(mtdf.COLOR_NAMES[:3]) + ["pink", "Red", "", 1, [1, 0, 0]]),
            ("size", [{"min": [0.01, 0.02, 0.03]}, {"max": [1, 1, 1]}, {"min": [1, 1, 1], "max": [0.1, 0.1, 0.1]},
                      {"min": [-1, 0, 0]}, {}, {"mid": [1, 1, 1]}, [0.1, 0.1, 0.1]]),
            ("region", [{"box": {"center": [0, 0, 0], "size": [1, 1, 1]}},
                        {"cylinder": {"center": [0, 0, 0], "radius": 0.5, "height": 1}},
                        {"box": {"center": [0, 0, 0], "size": [1, 1, 1]},
                         "cylinder": {"center": [0, 0, 0], "radius": 0.5, "height": 1}},
                        {"box": {"center": [0, 0, 0], "size": [0, 1, 1]}}, {"box": {"center": [0, 0]}},
                        {"cylinder": {"center": [0, 0, 0], "radius": -1, "height": 1}}, {"sphere": {}}, {}]),
            ("nearest_to", [[0, 0, 0], [1, 2, 3], [0, 0], None]),
            ("farthest_from", [[0, 0, 0], [0.5, -0.5, 0.1], "origin"]),
            ("rank", [0, 1, 2, -1, True, 1.5, mtdf.MAX_RULE_RANK, mtdf.MAX_RULE_RANK + 1, 10 ** 400]),
            ("extra", [1])])
        if rng.random() < 0.2:
            rule.clear()
        elif rng.random() < 0.15 and key in rule:
            del rule[key]
        else:
            rule[key] = rng.choice(values)
    else:
        descriptors = data.get("object_descriptors")
        if isinstance(descriptors, list) and descriptors:
            j = rng.randrange(len(descriptors))
            d = descriptors[j]
            as_other = d.get("name", "x") if isinstance(d, dict) else {"name": d, "rule": {"type": "box"}}
            descriptors[j] = rng.choice([as_other, {"name": "x"}, {"rule": {"type": "box"}},
                                         {"name": 1, "rule": {"type": "a"}},
                                         {"name": "x", "rule": {"type": "a"}, "extra": 1}, descriptors[0]])


def m_v2(rng, text):
    """Version 2's values and rules through the data (bench/mtdf_fuzz.py _v2_edit), written
    again in some style; a version 1 document first becomes version 2 with a trajectory."""
    try:
        data = yaml.safe_load(text)
    except Exception:                        # noqa: BLE001 - an earlier mutation broke it: keep the text
        return text
    if not isinstance(data, dict):
        return text
    if data.get("version", 1) == 1 and isinstance(data.get("keyframes"), list) and data["keyframes"] \
            and isinstance(data["keyframes"][0], dict) and rng.random() < 0.7:
        data["version"] = 2
        obj = data["keyframes"][0].get("object_descriptor")
        data["keyframes"][1:1] = [{"type": "trajectory", "object_descriptor": obj, "poses": [_POSE, _POSE],
                                   "speed": 0.1}]
    for _ in range(rng.choice([1, 1, 2, 3])):
        try:
            _v2_edit(rng, data)
        except (KeyError, IndexError, TypeError, AttributeError, ValueError):
            pass
    try:
        return yaml.safe_dump(data, sort_keys=rng.random() < 0.3, allow_unicode=rng.random() < 0.5,
                              default_flow_style=rng.choice([None, True, False]),
                              width=rng.choice([80, 10 ** 6]))
    except Exception:                        # noqa: BLE001 - e.g. a structure the emitter refuses
        return text


MUTATIONS = [(m_value, 3), (m_type_swap, 3), (m_duplicate_key, 3), (m_duplicate_block, 1), (m_deep, 1),
             (m_alias_bomb, 1), (m_anchor, 2), (m_number, 2), (m_string, 2), (m_tag, 2), (m_merge, 1),
             (m_edit, 3), (m_truncate, 1), (m_lines, 2), (m_data, 4), (m_rewrite, 6), (m_v2, 6)]
_NAMES = [m.__name__ for m, _ in MUTATIONS]
_WEIGHTS = [w for _, w in MUTATIONS]


def generate(rng):
    """(kind, input) for one run: kind names the generator (for the per-kind table)."""
    r = rng.random()
    if r < 0.06:
        return "raw_text", _random_text(rng, rng.randint(0, 400))
    if r < 0.08:
        return "raw_bytes", bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 300)))
    if r < 0.10:
        return "valid", rng.choice(BASES)
    text = rng.choice(BASES)
    picked = rng.choices(range(len(MUTATIONS)), weights=_WEIGHTS, k=rng.choice([1, 1, 1, 2, 3]))
    for i in picked:
        text = MUTATIONS[i][0](rng, text)
    kind = "+".join(_NAMES[i][2:] for i in picked) if len(picked) == 1 else "combined"
    if rng.random() < 0.03:
        return "bytes:" + kind, text.encode("utf-8", "surrogatepass")
    return kind, text


# -- the checks ----------------------------------------------------------------------------
def _unity_position(p):                      # docs/mtdf.md: (x, y, z) -> (z, -x, y)
    return [p[2], -p[0], p[1]]


def _unity_quaternion(q):                    # (x, y, z, w) -> (-z, x, -y, w)
    return [-q[2], q[0], -q[1], q[3]]


def _unity_axis(d):                          # an articulate axis: as a quaternion's axis
    return [-d[2], d[0], -d[1]]


def _unity_extent(s):                        # extents and per-axis tolerances: (|z|, |x|, |y|)
    return [abs(s[2]), abs(s[0]), abs(s[1])]


def _unit(v):
    norm = math.hypot(*v)                    # without overflow: [1e200, 1e200, 1e200] has a direction
    return [x / norm for x in v]


def _yaml_pose(pose, unity):
    if set(pose) != {"position", "orientation"}:
        raise ValueError(f"pose keys {list(pose)}")
    p = [float(v) for v in pose["position"]]
    q = _unit([float(v) for v in pose["orientation"]])
    return (_unity_position(p), _unity_quaternion(q)) if unity else (p, q)


def _yaml_rule(name, rule, unity, line):
    """The Rule docs/mtdf.md says a rule mapping reads as."""
    conv = _unity_position if unity else list
    want = {"name": name, "type": rule.get("type"), "color": rule.get("color"), "size_min": None,
            "size_max": None, "region": None, "nearest_to": None, "farthest_from": None,
            "rank": rule.get("rank", 0)}
    size = rule.get("size") or {}
    for key in ("min", "max"):
        if key in size:
            want[f"size_{key}"] = sorted((float(v) for v in size[key]), reverse=True)
    region = rule.get("region")
    if region is not None:
        if "box" in region:
            box = region["box"]
            c, e = [float(v) for v in box["center"]], [float(v) for v in box["size"]]
            want["region"] = ("box", conv(c), _unity_extent(e) if unity else e)
        else:
            cyl = region["cylinder"]
            want["region"] = ("cylinder", conv([float(v) for v in cyl["center"]]), float(cyl["radius"]),
                              float(cyl["height"]))
    for key in ("nearest_to", "farthest_from"):
        if key in rule:
            want[key] = conv([float(v) for v in rule[key]])
    return want


def yaml_task(text):
    """What `yaml.safe_load` reads from an accepted document, in Task terms (docs/mtdf.md)."""
    if isinstance(text, bytes):
        text = text.decode("utf-8")
    data = yaml.safe_load(text)
    if not isinstance(data, dict) or not set(data) <= mtdf.TOP_LEVEL_KEYS:
        raise ValueError(f"top level read as {type(data).__name__} with keys {list(data)[:10]}")
    frame = data.get("frame", "ros")
    unity = frame == "unity"
    version = data.get("version", 1)
    names, rules = [], {}
    for d in data["object_descriptors"]:
        if isinstance(d, dict):
            if version != 2 or set(d) != {"name", "rule"}:
                raise ValueError(f"a rule descriptor {list(d)} in version {version}")
            names.append(d["name"])
            rules[d["name"]] = _yaml_rule(d["name"], d["rule"], unity, 0)
        else:
            names.append(d)
    keyframes, places = [], {}
    for i, kf in enumerate(data["keyframes"]):
        kind = kf["type"]
        if not set(kf) <= mtdf.KEYFRAME_KEYS[kind] or (version == 1 and kind not in ("pick", "place")):
            raise ValueError(f"keyframe {i} read with keys {list(kf)} in version {version}")
        fields = {}
        if kind == "place":
            fields["position"], fields["orientation"] = _yaml_pose(kf["place_pose"], unity)
            places[kf["object_descriptor"]] = i
        elif kind == "trajectory":
            fields["poses"] = [sum(_yaml_pose(p, unity), []) for p in kf["poses"]]
            fields["times"] = [float(t) for t in kf["times"]] if "times" in kf else None
            fields["speed"] = float(kf["speed"]) if "speed" in kf else None
            tol = kf.get("tolerance", {})
            tp = [float(v) for v in tol.get("position", [0.001] * 3)]
            tr = [math.inf if v == "free" else float(v) for v in tol.get("rotation", [0.01] * 3)]
            fields["tolerance_position"] = _unity_extent(tp) if unity else tp
            fields["tolerance_rotation"] = _unity_extent(tr) if unity else tr
        elif kind == "articulate":
            point = [float(v) for v in kf["axis"]["point"]]
            direction = _unit([float(v) for v in kf["axis"]["direction"]])
            fields["axis_point"] = _unity_position(point) if unity else point
            fields["axis_direction"] = _unity_axis(direction) if unity else direction
            fields["angle"] = float(kf["angle"])
            fields["speed"] = float(kf.get("speed", 0.5))
        elif kind == "insert":
            direction = _unit([float(v) for v in kf["direction"]])
            fields["direction"] = _unity_position(direction) if unity else direction
            fields["depth"] = float(kf["depth"])
            fields["speed"] = float(kf.get("speed", 0.01))
        keyframes.append((kind, kf["object_descriptor"], fields))
    return {"version": version, "frame": frame, "name": data.get("name", ""),
            "object_descriptors": names, "keyframes": keyframes, "places": places, "rules": rules}


_V2_FIELDS = ("position", "orientation", "poses", "times", "speed", "tolerance_position", "tolerance_rotation",
              "axis_point", "axis_direction", "angle", "direction", "depth")
_NORMALISED = {"orientation", "poses", "axis_direction", "direction"}   # compared to 1e-12


def _same(got, want, close):
    if want is None or got is None:
        return got is None and want is None
    if isinstance(want, (int, float)):
        return isinstance(got, (int, float)) and (math.isclose(got, want, rel_tol=1e-12, abs_tol=1e-15)
                                                  if close else float(got) == want)
    if isinstance(want, str):
        return got == want
    try:
        got = [float(v) for v in (got.ravel() if hasattr(got, "ravel") else got)]
    except (TypeError, ValueError):
        return False
    flat = []
    for v in want:
        flat += v if isinstance(v, list) else [v]
    return len(got) == len(flat) and all(
        (math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15) if close else a == b) for a, b in zip(got, flat))


def _rule_difference(rule, want):
    if type(rule).__name__ != "Rule":
        return f"{type(rule).__name__} where yaml has a rule"
    for key in ("name", "type", "color", "rank"):
        if getattr(rule, key) != want[key] or type(getattr(rule, key)) is not type(want[key]):
            return f"{key} {getattr(rule, key)!r:.40} vs yaml {want[key]!r:.40}"
    for key in ("size_min", "size_max", "nearest_to", "farthest_from"):
        if not _same(getattr(rule, key), want[key], False):
            return f"{key} {getattr(rule, key)!r:.60} vs yaml {want[key]!r:.60}"
    region, w = rule.region, want["region"]
    if (region is None) != (w is None):
        return f"region {region!r:.60} vs yaml {w!r:.60}"
    if w is not None:
        kind = w[0]
        if list(region) != [kind] or len(region[kind]) != len(w) - 1 or \
                not all(_same(a, b, False) for a, b in zip(region[kind], w[1:])):
            return f"region {region!r:.80} vs yaml {w!r:.80}"
    return ""


def difference(task, text):
    """'' when the Task is what YAML reads, else what differs."""
    try:
        want = yaml_task(text)
    except Exception as exc:                 # noqa: BLE001 - YAML cannot read it, or reads no task
        return f"yaml.safe_load: {type(exc).__name__}: {str(exc)[:200]}"
    for key in ("version", "frame", "name", "object_descriptors", "places"):
        got = getattr(task, key)
        if got != want[key] or type(got) is not type(want[key]):
            return f"{key}: parse {got!r:.80} vs yaml {want[key]!r:.80}"
    if list(task.rules) != list(want["rules"]):
        return f"rules: parse {list(task.rules)!r:.80} vs yaml {list(want['rules'])!r:.80}"
    for name, rule in task.rules.items():
        wrong = _rule_difference(rule, want["rules"][name])
        if wrong:
            return f"rule {name!r:.40}: {wrong}"
    if len(task.keyframes) != len(want["keyframes"]):
        return f"{len(task.keyframes)} keyframes vs yaml {len(want['keyframes'])}"
    for i, (kf, (kind, obj, fields)) in enumerate(zip(task.keyframes, want["keyframes"])):
        if (kf.index, kf.type, kf.object) != (i, kind, obj) or type(kf.object) is not str:
            return f"keyframe {i}: {kf.type} {kf.object!r:.40} vs yaml {kind} {obj!r:.40}"
        for key in _V2_FIELDS:
            got, w = getattr(kf, key), fields.get(key)
            if not _same(got, w, key in _NORMALISED):
                return f"keyframe {i}: {key} {got!r:.80} vs yaml {w!r:.80}"
    return ""


def check(text):
    """One input through mtdf.parse: dict(outcome accepted / refused / crashed, seconds,
    longest problem text, length of str(error), what is wrong: '' when nothing)."""
    t0 = time.process_time()       # CPU time: what a parse costs, whatever else runs
    try:
        task = mtdf.parse(text)
        outcome = "accepted"
    except mtdf.MtdfError as exc:
        outcome, task, error = "refused", None, exc
    except Exception:                        # noqa: BLE001 - what this bench is looking for
        seconds = time.process_time() - t0
        return {"outcome": "crashed", "seconds": seconds, "longest": 0, "str": 0,
                "wrong": traceback.format_exc(limit=6)}
    seconds = time.process_time() - t0
    result = {"outcome": outcome, "seconds": seconds, "longest": 0, "str": 0, "wrong": ""}
    if task is not None:
        result["wrong"] = difference(task, text)
        if result["wrong"]:
            result["outcome"] = "changed"
        return result
    problems = error.errors
    result["longest"] = max((len(p.text) for p in problems), default=0)
    result["str"] = len(str(error))
    wrong = []
    if not problems:
        wrong.append("an MtdfError without problems")
    for p in problems:
        if not isinstance(p.text, str) or len(p.text) > mtdf.MAX_PROBLEM_CHARS:
            wrong.append(f"problem of {len(p.text)} characters: {p.text[:80]!r}")
        try:
            p.text.encode("utf-8")
        except UnicodeError:
            wrong.append(f"problem text not UTF-8: {p.text[:80]!r}")
        if type(p.line) is not int or p.line < 0 or type(p.keyframe) is not int or p.keyframe < -1:
            wrong.append(f"problem line {p.line!r} keyframe {p.keyframe!r}")
    if len(str(error)) > (mtdf.MAX_PROBLEM_CHARS + 2) * (mtdf.ERROR_STR_PROBLEMS + 1):
        wrong.append(f"str(MtdfError) of {len(str(error))} characters")
    result["wrong"] = "; ".join(wrong)
    return result


# -- the bench -----------------------------------------------------------------------------
def _percentile(values, q):
    values = sorted(values)
    return values[min(len(values) - 1, int(math.ceil(q * len(values))) - 1)] if values else 0.0


def run(n, seed, progress=None):
    rng = random.Random(seed)
    rows = []
    for i in range(n):
        kind, text = generate(rng)
        r = check(text)
        r["kind"] = kind
        r["input"] = text
        rows.append(r)
        if progress and (i + 1) % progress == 0:
            print(f"  {i + 1} inputs", file=sys.stderr, flush=True)
    return rows


def summary(rows):
    ms = [1000 * r["seconds"] for r in rows]
    return {"inputs": len(rows), "accepted": sum(r["outcome"] == "accepted" for r in rows),
            "refused": sum(r["outcome"] == "refused" for r in rows),
            "crashed": sum(r["outcome"] == "crashed" for r in rows),
            "over 1 s": sum(r["seconds"] > SLOW_S for r in rows),
            "silently changed": sum(r["outcome"] == "changed" for r in rows),
            "bad messages": sum(r["outcome"] == "refused" and bool(r["wrong"]) for r in rows),
            "slowest ms": f"{max(ms):.1f}" if ms else "-", "p99 ms": f"{_percentile(ms, 0.99):.1f}",
            "largest message": max((r["longest"] for r in rows), default=0),
            "longest str(error)": max((r["str"] for r in rows), default=0)}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, default=10000, help="inputs (10000)")
    parser.add_argument("--seed", type=int, default=1, help="random.Random seed (1)")
    parser.add_argument("--by-kind", action="store_true", help="also a table per generator")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from markdown import out, table
    import platform
    t0 = time.perf_counter()
    rows = run(args.n, args.seed, progress=max(1000, args.n // 10))
    wall = time.perf_counter() - t0
    out(f"MTDF reader fuzz: {args.n} inputs, seed {args.seed}, PyYAML {yaml.__version__} "
        f"({'libyaml' if mtdf._LOADER is not yaml.SafeLoader else 'pure Python'}), Python "
        f"{platform.python_version()}, {wall:.1f} s wall")
    out()
    s = summary(rows)
    table(list(s), [list(s.values())])
    if args.by_kind:
        out()
        kinds = sorted({r["kind"] for r in rows})
        table(["generator", "inputs", "accepted", "refused", "crashed", "changed", "slowest ms"],
              [[k, len(g), sum(r["outcome"] == "accepted" for r in g), sum(r["outcome"] == "refused" for r in g),
                sum(r["outcome"] == "crashed" for r in g), sum(r["outcome"] == "changed" for r in g),
                f"{1000 * max(r['seconds'] for r in g):.1f}"]
               for k in kinds for g in [[r for r in rows if r["kind"] == k]]])
    bad = [r for r in rows if r["outcome"] in ("crashed", "changed") or r["wrong"] or r["seconds"] > SLOW_S]
    for r in bad[:10]:
        out()
        out(f"{r['outcome']} ({r['kind']}, {1000 * r['seconds']:.0f} ms): input {r['input'][:300]!r}")
        out(r["wrong"])
    slow = sorted(rows, key=lambda r: -r["seconds"])[:3]
    out()
    out("slowest: " + "; ".join(f"{1000 * r['seconds']:.1f} ms ({r['kind']}, {len(r['input']):,} chars)"
                                for r in slow))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
