"""How a controller's axis values relate to the URDF's joint values, per robot model.

Industrial controllers do not always count their axes as the URDF does. A Fanuc with a
parallel J2/J3 linkage reports J3 against the horizon, not against the upper arm:
fanuc_driver sends J3_controller = J3_urdf - J23_factor * J2_urdf (fanuc_utils.h
`linkage_transform`, called with -J23_factor in fanuc_joint_streamer_node.cpp; the support
packages' robot_interface_streaming_*.launch give J23_factor). abb_driver with J23_coupled
sends J3_controller = J3 + J2 (abb_joint_downloader_node.cpp with abb_utils.cpp). Every
program export and every controller back-end applies the same JointConvention, read from the
`joint_convention` key of the cell's controller.yaml:

    controller[a] = signs[a] * (q[a] + sum(factor * q[from] for the couplings on a)) + offsets[a]

ROS-free (numpy only). Axes are 0-based indices into the controller's joints in controller
order here; the YAML form numbers them from 1, as integrators write them."""
import math
from dataclasses import dataclass

import numpy as np

IDENTITY_SOURCE = "identity (controller values are the URDF's)"
_KEYS = ("source", "couplings", "signs", "offsets")


class JointConventionError(ValueError):
    """A joint convention that cannot be used; the message names the field at fault."""


def _is_int(v):
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _finite(v):
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class JointConvention:
    """Controller axis values from URDF joint values (to_controller) and back (from_controller)."""
    couplings: tuple = ()   # ((axis, from_axis, factor), ...), 0-based, controller order
    signs: tuple = ()       # per axis +1 / -1; () = all +1
    offsets: tuple = ()     # per axis, rad (or m); () = all 0
    source: str = IDENTITY_SOURCE

    def __post_init__(self):
        couplings = []
        for i, c in enumerate(self.couplings or ()):
            where = f"couplings[{i}]"
            try:
                axis, frm, factor = c
            except (TypeError, ValueError):
                raise JointConventionError(f"{where}: must be (axis, from_axis, factor), got {c!r}") from None
            if not _is_int(axis) or axis < 0:
                raise JointConventionError(f"{where}: axis must be an axis index from 0, got {axis!r}")
            if not _is_int(frm) or frm < 0:
                raise JointConventionError(f"{where}: from_axis must be an axis index from 0, got {frm!r}")
            if axis == frm:
                raise JointConventionError(f"{where}: an axis cannot be coupled to itself (axis {axis})")
            if not _finite(factor):
                raise JointConventionError(f"{where}: factor must be a finite number, got {factor!r}")
            couplings.append((int(axis), int(frm), float(factor)))
        targets = {a for a, _, _ in couplings}
        for i, (a, f, _) in enumerate(couplings):
            if f in targets:
                raise JointConventionError(
                    f"couplings[{i}]: the source axis {f} is itself the target of a coupling; a source must be an "
                    f"uncoupled axis (so that the inverse is exact)")
        seen = set()
        for i, (a, f, _) in enumerate(couplings):
            if (a, f) in seen:
                raise JointConventionError(f"couplings[{i}]: axis {a} is coupled to axis {f} twice; give one factor")
            seen.add((a, f))
        signs = tuple(self.signs or ())
        for i, s in enumerate(signs):
            if not _finite(s) or s not in (1, -1):
                raise JointConventionError(f"signs[{i}]: must be +1 or -1, got {s!r}")
        offsets = tuple(self.offsets or ())
        for i, o in enumerate(offsets):
            if not _finite(o):
                raise JointConventionError(f"offsets[{i}]: must be a finite number (rad or m), got {o!r}")
        if signs and offsets and len(signs) != len(offsets):
            raise JointConventionError(f"signs and offsets: {len(signs)} signs but {len(offsets)} offsets; give one "
                                       f"per axis")
        if not isinstance(self.source, str):
            raise JointConventionError(f"source: must be a text saying where the values come from, "
                                       f"got {self.source!r}")
        object.__setattr__(self, "couplings", tuple(couplings))
        object.__setattr__(self, "signs", tuple(int(s) for s in signs))
        object.__setattr__(self, "offsets", tuple(float(o) for o in offsets))

    # ------------------------------------------------------------------------ shape
    @property
    def min_axes(self):
        """The fewest axes a configuration must have for this convention."""
        n = max([max(a, f) + 1 for a, f, _ in self.couplings] + [len(self.signs), len(self.offsets), 0])
        return n

    def check_axes(self, n, where="joint_convention"):
        """Raise JointConventionError naming the field when the convention does not fit n axes."""
        for i, (a, f, _) in enumerate(self.couplings):
            if max(a, f) >= n:
                raise JointConventionError(f"{where}: couplings[{i}]: axis {max(a, f) + 1} (1-based) does not exist: "
                                           f"the controller has {n} axes")
        for name, values in (("signs", self.signs), ("offsets", self.offsets)):
            if values and len(values) != n:
                raise JointConventionError(f"{where}: {name}: {len(values)} values for {n} axes; give one per axis")

    def _array(self, q, what):
        a = np.array(q, dtype=float)
        if a.ndim == 0:
            raise JointConventionError(f"{what}: a configuration is an array of axis values, got a scalar")
        self.check_axes(a.shape[-1])
        return a

    # ------------------------------------------------------------------- transform
    def to_controller(self, q):
        """Controller axis values of URDF joint values q (..., n), controller order."""
        q = self._array(q, "to_controller")
        c = q.copy()
        for a, f, k in self.couplings:
            c[..., a] += k * q[..., f]
        if self.signs:
            c *= np.asarray(self.signs, float)
        if self.offsets:
            c += np.asarray(self.offsets, float)
        return c

    def from_controller(self, c):
        """URDF joint values of controller axis values c (..., n): the inverse of to_controller."""
        c = self._array(c, "from_controller")
        u = c.copy()
        if self.offsets:
            u -= np.asarray(self.offsets, float)
        if self.signs:
            u *= np.asarray(self.signs, float)          # signs are +-1: their own inverse
        q = u.copy()
        for a, f, k in self.couplings:
            q[..., a] -= k * u[..., f]                   # u[f] == q[f]: a source is never a target
        return q

    @property
    def is_identity(self):
        return (not any(k != 0.0 for _, _, k in self.couplings) and all(s == 1 for s in self.signs)
                and all(o == 0.0 for o in self.offsets))

    # ----------------------------------------------------------------------- text
    def formulas(self):
        """['J3 = J3_urdf - 1*J2_urdf', ...] for the axes that differ from the URDF (1-based)."""
        axes = sorted({a for a, _, k in self.couplings if k != 0.0}
                      | {i for i, s in enumerate(self.signs) if s != 1}
                      | {i for i, o in enumerate(self.offsets) if o != 0.0})
        out = []
        for a in axes:
            term = f"J{a + 1}_urdf"
            for axis, f, k in self.couplings:
                if axis == a and k != 0.0:
                    term += f" {'-' if k < 0 else '+'} {_g(abs(k))}*J{f + 1}_urdf"
            sign = self.signs[a] if self.signs else 1
            if sign == -1:
                term = f"-({term})" if " " in term else f"-{term}"
            off = self.offsets[a] if self.offsets else 0.0
            if off != 0.0:
                term += f" {'-' if off < 0 else '+'} {_g(abs(off))}"
            out.append(f"J{a + 1} = {term}")
        return out

    def describe(self):
        """One line for program headers and logs: the formulas and where they come from."""
        if self.is_identity:
            if self.source == IDENTITY_SOURCE:
                return "identity: controller axes = URDF joints"
            why = self.source[len("identity"):].lstrip(" :") if self.source.startswith("identity") else self.source
            return f"identity: controller axes = URDF joints ({why})"
        return f"{'; '.join(self.formulas())} ({self.source})"

    # ----------------------------------------------------------------------- YAML
    def to_dict(self):
        """The YAML form of controller.yaml's joint_convention (1-based axis numbers)."""
        d = {"source": self.source,
             "couplings": [{"axis": a + 1, "from": f + 1, "factor": k} for a, f, k in self.couplings]}
        if self.signs:
            d["signs"] = list(self.signs)
        if self.offsets:
            d["offsets"] = list(self.offsets)
        return d

    @classmethod
    def from_dict(cls, d, where="joint_convention"):
        """JointConvention of the YAML form; None gives the identity. Errors name `where` and the key."""
        if d is None:
            return cls(source=f"{IDENTITY_SOURCE}: {where} is empty")
        if not isinstance(d, dict):
            raise JointConventionError(f"{where}: must be a mapping with source, couplings, signs, offsets; "
                                       f"got {type(d).__name__}")
        for key in d:
            if key not in _KEYS:
                raise JointConventionError(f"{where}.{key}: unknown key (known: {', '.join(_KEYS)})")
        source = d.get("source", f"{where} (no source given)")
        if not isinstance(source, str) or not source.strip():
            raise JointConventionError(f"{where}.source: must be a text naming where the values come from, "
                                       f"got {source!r}")
        raw = d.get("couplings") or []
        if not isinstance(raw, list):
            raise JointConventionError(f"{where}.couplings: must be a list of {{axis, from, factor}}, got {raw!r}")
        couplings = []
        for i, c in enumerate(raw):
            w = f"{where}.couplings[{i}]"
            if not isinstance(c, dict):
                raise JointConventionError(f"{w}: must be a mapping {{axis: N, from: M, factor: F}}, got {c!r}")
            for key in c:
                if key not in ("axis", "from", "factor"):
                    raise JointConventionError(f"{w}.{key}: unknown key (known: axis, from, factor)")
            for key in ("axis", "from", "factor"):
                if key not in c:
                    raise JointConventionError(f"{w}.{key}: missing")
            for key in ("axis", "from"):
                if not _is_int(c[key]) or c[key] < 1:
                    raise JointConventionError(f"{w}.{key}: must be an axis number from 1, got {c[key]!r}")
            if not _finite(c["factor"]):
                raise JointConventionError(f"{w}.factor: must be a finite number, got {c['factor']!r}")
            couplings.append((c["axis"] - 1, c["from"] - 1, float(c["factor"])))
        targets = {a for a, _, _ in couplings}
        for i, (a, f, _) in enumerate(couplings):
            w = f"{where}.couplings[{i}]"
            if a == f:
                raise JointConventionError(f"{w}: axis {a + 1} cannot be coupled to itself")
            if f in targets:
                raise JointConventionError(f"{w}.from: axis {f + 1} is itself the target of a coupling; a source "
                                           f"must be an uncoupled axis (so that the inverse is exact)")
            if any((a, f) == (b, g) for b, g, _ in couplings[:i]):
                raise JointConventionError(f"{w}: axis {a + 1} is coupled to axis {f + 1} twice; give one factor")
        lists = {}
        for key in ("signs", "offsets"):
            v = d.get(key)
            if v is None:
                lists[key] = ()
                continue
            if not isinstance(v, list):
                raise JointConventionError(f"{where}.{key}: must be a list with one value per axis, got {v!r}")
            for i, x in enumerate(v):
                if key == "signs" and (not _finite(x) or x not in (1, -1)):
                    raise JointConventionError(f"{where}.signs[{i}]: must be 1 or -1, got {x!r}")
                if key == "offsets" and not _finite(x):
                    raise JointConventionError(f"{where}.offsets[{i}]: must be a finite number (rad, or m for a "
                                               f"linear axis), got {x!r}")
            lists[key] = tuple(v)
        try:
            return cls(tuple(couplings), lists["signs"], lists["offsets"], source)
        except JointConventionError as exc:
            raise JointConventionError(f"{where}: {exc}") from None


def _g(x):
    return f"{x:g}"


def from_controller_yaml(d, where="controller.yaml"):
    """The convention under the 'joint_convention' key of a cell's controller.yaml mapping
    (or its namespace's parameters); the identity when the key is absent."""
    if d is None:
        return JointConvention(source=f"{IDENTITY_SOURCE}: {where} is empty")
    if not isinstance(d, dict):
        raise JointConventionError(f"{where}: must be a mapping, got {type(d).__name__}")
    if "joint_convention" not in d:
        return JointConvention(source=f"{IDENTITY_SOURCE}: {where} has no joint_convention")
    return JointConvention.from_dict(d["joint_convention"], f"{where}: joint_convention")


def load(path):
    """The convention of a controller.yaml file (identity when it has no joint_convention)."""
    import yaml
    try:
        with open(path, encoding="utf-8") as f:
            data = yaml.safe_load(f)
    except OSError as exc:
        raise JointConventionError(f"{path}: cannot read ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise JointConventionError(f"{path}: not valid YAML: {exc}") from None
    return from_controller_yaml(data, str(path))


def j23_coupling(factor, source, axes=6):
    """The J2/J3 linkage convention controller J3 = J3_urdf + factor * J2_urdf (0: identity)."""
    if factor == 0:
        return JointConvention(source=source)
    if axes < 3:
        raise JointConventionError(f"a J2/J3 coupling needs at least 3 axes, the arm has {axes}")
    return JointConvention(((2, 1, float(factor)),), source=source)
