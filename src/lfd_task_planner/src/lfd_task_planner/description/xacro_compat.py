"""ROS 1 xacro as today's support packages use it, on the pinned xacro 1.13.3 and PyYAML 6.

Why: xacro 1.13.3 (2018) predates what current descriptions rely on, and PyYAML 6 broke
the YAML loading it has:

- `load_yaml()` calls `yaml.load(f)` without a Loader, a TypeError since PyYAML 6
  ("load() missing 1 required positional argument: 'Loader'");
- the `xacro.` namespace (`xacro.load_yaml`, `xacro.arg`, `xacro.dotify`, `xacro.abs_filename`,
  `xacro.message` / `warning` / `error` / `fatal` / `print_location`, `xacro.tokenize`) and the
  `math.` and `python.` namespaces came with xacro 1.14 (Noetic), as did `len`, `abs`,
  `sorted`, `range` ... inside `${}`, dotted access to loaded YAML (`cfg.kinematics.shoulder`)
  and the YAML tags `!degrees` / `!radians`;
- `$(dirname)` needs the name of the file being processed, which 1.13.3 does not hand to
  roslaunch's substitution args.

`expand(path, args)` runs the installed xacro with these supplied for the duration of the
call (under a lock, restored afterwards; nothing in site-packages changes), and turns any
xacro, XML or YAML failure into one line naming the file, the problem and the fix
(`XacroError`). `$(eval ...)`, `$(arg)`, `$(find)`, `xacro:arg` and macros are xacro's own.

    python -m lfd_task_planner.description.xacro_compat CELL.xacro [name:=value ...] > cell.urdf

is the command-line equivalent of `xacro` with these features (the `xacro` command itself is
the pinned 1.13.3)."""
import logging
import math
import os
import re
import sys
import threading
import types

LOG = logging.getLogger("lfd_task_planner.xacro")
_LOCK = threading.RLock()

# builtins a ${} expression may use: xacro 1.13's own list plus what 1.14 exposes
_EXTRA_BUILTINS = ("len", "abs", "all", "any", "bool", "complex", "divmod", "enumerate", "filter",
                   "frozenset", "hash", "isinstance", "issubclass", "ord", "repr", "reversed",
                   "slice", "set", "sum", "tuple", "type", "zip", "sorted", "range", "list", "dict",
                   "map", "str", "float", "int", "min", "max", "round", "True", "False", "None")


class XacroError(ValueError):
    """A xacro file cannot be expanded; the message is one line with the fix."""


# --------------------------------------------------------------------------------- YAML
class YamlDict(dict):
    """A loaded YAML mapping that also allows attribute access (xacro 1.14's dotify)."""

    def __getattr__(self, name):
        try:
            return self[name]
        except KeyError:
            raise AttributeError(f"the YAML mapping has no key '{name}'") from None


def dotify(value):
    """Mappings (also nested, also inside lists) as YamlDict."""
    if isinstance(value, dict):
        return YamlDict((k, dotify(v)) for k, v in value.items())
    if isinstance(value, list):
        return [dotify(v) for v in value]
    return value


def _angle(text):
    """A YAML scalar of an angle tag: a number or an expression of math names (pi/2)."""
    try:
        return float(text)
    except ValueError:
        pass
    names = {k: v for k, v in vars(math).items() if not k.startswith("_")}
    try:
        return float(eval(str(text), {"__builtins__": {}}, names))   # noqa: S307 - math names only
    except Exception as exc:  # noqa: BLE001 - any bad expression is the same error
        raise ValueError(f"'{text}' is not a number or an expression of math names") from exc


def _loader():
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_constructor("!degrees", lambda loader, node: math.radians(_angle(loader.construct_scalar(node))))
    Loader.add_constructor("!radians", lambda loader, node: _angle(loader.construct_scalar(node)))
    return Loader


def load_yaml(filename):
    """xacro's load_yaml with a safe loader: the file relative to the xacro file that asks
    for it, `!degrees` / `!radians` converted to radians, mappings with dotted access."""
    import xacro
    import yaml
    path = xacro.abs_filename_spec(str(filename))
    try:
        with open(path) as f:
            data = yaml.load(f, Loader=_loader())        # noqa: S506 - a SafeLoader subclass
    except OSError as exc:
        raise xacro.XacroException(f"load_yaml: cannot read {path}: {exc.strerror}") from None
    except (yaml.YAMLError, ValueError) as exc:
        raise xacro.XacroException(f"load_yaml: {path}: {' '.join(str(exc).split())}") from None
    xacro.all_includes.append(path)
    return dotify(data)


# --------------------------------------------------------------------------- symbols
def _symbols(xacro, messages):
    """The names xacro 1.14 adds to ${} expressions, bound to this run."""
    import builtins

    def note(level):
        def say(*args, **_kwargs):
            messages.append((level, " ".join(str(a) for a in args)))
            return ""
        return say

    def arg(name):
        args = xacro.substitution_args_context.get("arg", {})
        if name not in args:
            raise xacro.XacroException(f"undefined substitution argument '{name}'")
        return args[name]

    def fatal(*args):
        raise xacro.XacroException(" ".join(str(a) for a in args))

    def tokenize(text, sep=",; ", skip_empty=True):
        parts = re.split("[" + re.escape(sep) + "]", str(text))
        return [p for p in parts if p] if skip_empty else parts

    def print_location(*_args, **_kwargs):
        stack = [f for f in xacro.filestack if f]
        messages.append(("message", "in file: " + " <- ".join(reversed(stack))))
        return ""

    allowed = {k: getattr(builtins, k) for k in _EXTRA_BUILTINS}
    math_names = {k: v for k, v in vars(math).items() if not k.startswith("_")}
    return {
        "__builtins__": allowed,
        "load_yaml": load_yaml,
        "xacro": types.SimpleNamespace(load_yaml=load_yaml, dotify=dotify, abs_filename=xacro.abs_filename_spec,
                                       arg=arg, message=note("message"), warning=note("warning"),
                                       error=note("error"), print_location=print_location, fatal=fatal,
                                       tokenize=tokenize),
        "math": types.SimpleNamespace(**math_names),
        "python": types.SimpleNamespace(**{k: v for k, v in allowed.items() if k not in ("True", "False", "None")}),
        **{k: allowed[k] for k in ("len", "abs", "sorted", "range")},
    }


_FIND_PATH = [None]


def _fresh_find():
    """$(find) goes through roslaunch's one RosPack, made on first use: make it again when
    ROS_PACKAGE_PATH has changed since (a package added to the path is found then)."""
    try:
        from roslaunch import substitution_args
    except ImportError:
        return
    path = os.environ.get("ROS_PACKAGE_PATH", "")
    if _FIND_PATH[0] != path:
        substitution_args._rospack = None
        _FIND_PATH[0] = path


class _Patched:
    """xacro's module state with the compatibility symbols, restored on exit."""

    def __init__(self, xacro):
        self.xacro = xacro
        self.messages = []

    def __enter__(self):
        x = self.xacro
        self.saved_symbols = dict(x.global_symbols)
        self.saved = {name: getattr(x, name) for name in ("load_yaml", "eval_extension", "warning", "message",
                                                          "error", "print_location")}
        x.global_symbols.update(_symbols(x, self.messages))
        original_extension = self.saved["eval_extension"]

        def eval_extension(text):
            # $(dirname) is the folder of the file being read (roslaunch reads context['filename'])
            current = x.filestack[-1] if x.filestack and x.filestack[-1] else None
            x.substitution_args_context["filename"] = current
            return original_extension(text)

        def capture(level):
            def say(*args, **_kwargs):
                self.messages.append((level, " ".join(str(a) for a in args)))
            return say

        x.load_yaml = load_yaml
        x.eval_extension = eval_extension
        _fresh_find()
        x.warning, x.message, x.error = capture("warning"), capture("message"), capture("error")
        x.print_location = lambda *a, **k: None
        del x.all_includes[:]
        return self

    def __exit__(self, *exc):
        x = self.xacro
        x.global_symbols.clear()
        x.global_symbols.update(self.saved_symbols)
        for name, value in self.saved.items():
            setattr(x, name, value)
        x.substitution_args_context.pop("filename", None)
        x.substitution_args_context["arg"] = {}
        return False


# ---------------------------------------------------------------------------- errors
def _hint(text):
    """The fix for a xacro failure, from its message."""
    m = re.search(r"unknown macro name:? '?(?:xacro:)?([\w.]+)", text)
    if m:
        name = m.group(1)
        fix = (f"no macro '{name}' is defined here: include the file that defines it "
               f"(<xacro:include filename=\"$(find PACKAGE)/urdf/FILE.xacro\"/>) or correct the name")
        if "gripper" in name and name != "lfd_two_finger_gripper":
            fix += ("; the project's gripper macro is lfd_two_finger_gripper, in "
                    "$(find lfd_robots)/gripper/urdf/two_finger_gripper.xacro")
        return fix
    m = re.search(r"resource not found:?\s*(\S+)", text, re.I) or re.search(r"\[(\S+)\] (?:is )?not found", text)
    if m:
        pkg = m.group(1).strip("'\"")
        return (f"package '{pkg}' is not on ROS_PACKAGE_PATH: add the folder that holds it "
                f"(export ROS_PACKAGE_PATH=FOLDER:$ROS_PACKAGE_PATH)")
    m = re.search(r"Undefined substitution argument:?\s*(\S+)", text) or \
        re.search(r"undefined substitution argument '([^']+)'", text)
    if m:
        name = m.group(1).strip("'\"")
        return f"the xacro argument '{name}' has no value and no default: pass {name}:=VALUE"
    m = re.search(r"No such file or directory:?\s*(\S+)", text)
    if m:
        return f"the file {m.group(1)} does not exist: correct the filename or the package"
    m = re.search(r"name '(\w+)' is not defined", text)
    if m:
        return f"'{m.group(1)}' is neither a property, a macro parameter nor a known function here"
    if "missing 1 required positional argument: 'Loader'" in text:
        return "xacro's own load_yaml fails with PyYAML 6: expand through lfd_task_planner.description.xacro_compat"
    return ""


def _one_line(text):
    return " ".join(str(text).split())


def describe(exc, path, xacro):
    """One line: where (the innermost file xacro was reading), what, and the fix."""
    stack = [f for f in (getattr(xacro, "filestack", None) or []) if f]
    where = stack[-1] if stack else str(path)
    text = re.sub(r"\s*ROS path \[\d+\]=\S+", "", _one_line(exc))    # rospkg lists every path
    macros = [m.body.getAttribute("name") for m in getattr(exc, "macros", []) if getattr(m, "body", None)]
    if macros:
        text += f" (in macro {' <- '.join(macros)})"
    if type(exc).__name__ == "ExpatError":
        text = f"not well-formed XML: {text}"
    hint = _hint(text)
    return f"xacro: {where}: {text}" + (f"; {hint}" if hint else "")


# ---------------------------------------------------------------------------- expand
def expand(path, args=None):
    """URDF text of a xacro file with the given xacro arguments (name -> value)."""
    import xacro
    from xml.parsers.expat import ExpatError
    path = str(path)
    if not os.path.isfile(path):
        raise XacroError(f"xacro: {path}: no such file")
    mappings = {str(k): str(v) for k, v in (args or {}).items()}
    with _LOCK:
        with _Patched(xacro) as run:
            try:
                doc = xacro.process_file(path, mappings=mappings)
            except (xacro.XacroException, ExpatError, NameError, TypeError, ValueError, KeyError,
                    AttributeError, OSError, SyntaxError) as exc:
                raise XacroError(describe(exc, path, xacro)) from exc
            except Exception as exc:  # noqa: BLE001 - roslaunch and rospkg raise their own types
                raise XacroError(describe(exc, path, xacro)) from exc
            text = doc.toprettyxml(indent="  ")
        for level, message in run.messages:
            if "inconsistent namespace redefinitions" in message:
                continue                       # ros.org vs wiki.ros.org xacro URIs: harmless
            (LOG.warning if level in ("warning", "error") else LOG.info)("xacro: %s", _one_line(message))
    return text


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__.split("\n\n")[-1].strip().splitlines()[0].strip(), file=sys.stderr)
        return 2
    args = {}
    for item in argv[1:]:
        key, sep, value = item.partition(":=")
        if not sep or not key:
            print(f"xacro_compat: {item!r}: expected name:=value", file=sys.stderr)
            return 2
        args[key] = value
    try:
        sys.stdout.write(expand(argv[0], args))
    except XacroError as exc:
        print(exc, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
