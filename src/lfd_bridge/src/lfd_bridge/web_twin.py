"""The web twin's HTTP side, on the rosbridge endpoint's port (lfd_bridge.rosbridge): plain
GET requests get the page, its scripts, the vendored three.js (src/lfd_bridge/web/vendor,
fetched by scripts/setup.sh from the npm registry), the robot description and the meshes
it names; WebSocket upgrades on the same port are the rosbridge protocol.

    /                      the page (web/index.html); with a token, ?token= sets a cookie
    /app/..., /vendor/...  files under web/
    /config.json           namespace, rights (may it plan, execute), task origin and name,
                           which description the page draws and why ("display")
    /robot_description     the URDF (the node's robot_description parameter: what the
                           planner uses)
    /visual_description    the URDF the page draws (the display description, below)
    /package/<pkg>/<path>  a visual mesh of the display description's package:// URLs (only
                           those, and image files beside them: no other file of any package,
                           not even the collision meshes, is served)

The display description (DisplayDescription): the robot as the page draws it, with the same
links and joints as robot_description (names, types, parents, children, origins, axes), so
that joint_states drive it, but with other visual geometry: the vendor's visual meshes while
the planner keeps robot_description's primitives. It is a given URDF text
(~visual_description), or a cell's xacro expanded with use_meshes:=true (~visual_xacro; by
default the lfd_robots cell robot_description was made from, `<cell>_cell`), taken only when
every package:// mesh of its visuals is a file on ROS_PACKAGE_PATH; otherwise the page draws
robot_description itself, and config.json's "display" says why.

Before a request gets here, the server checked its Host, Origin and token
(lfd_bridge.web_access): with a token set, every request must carry it (?token= or the
cookie the page sets); without it the answer is 401 with what to add to the URL. The page
may not be framed by other pages (frame-ancestors 'none'), and it sends no Referer.
"""
import json
import math
import mimetypes
import os
import re
import threading
import urllib.parse
import xml.etree.ElementTree as ET
from pathlib import Path

from .rosbridge import TOKEN_COOKIE, http_response

WEB_ROOT = Path(__file__).resolve().parents[2] / "web"
TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
         ".mjs": "text/javascript; charset=utf-8", ".css": "text/css; charset=utf-8",
         ".json": "application/json", ".stl": "model/stl", ".dae": "model/vnd.collada+xml",
         ".obj": "model/obj", ".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg",
         ".svg": "image/svg+xml", ".txt": "text/plain; charset=utf-8"}
MESH_TEXTURES = (".png", ".jpg", ".jpeg", ".tga")
_PACKAGE_URL = re.compile(r"package://([A-Za-z0-9_]+)/([^\"'<>\s]+)")


def content_type(path):
    return TYPES.get(Path(path).suffix.lower()) or mimetypes.guess_type(str(path))[0] or "application/octet-stream"


def inside(root, path):
    """The real path of root/path when it stays inside root (no .., no links out), else None."""
    root = Path(root).resolve()
    try:
        full = (root / path).resolve()
    except (OSError, RuntimeError):
        return None
    if full != root and root not in full.parents:
        return None
    return full if full.is_file() else None


class DisplayError(ValueError):
    """A given display description (~visual_description, ~visual_xacro) that cannot be
    drawn in robot_description's place; the message names the parameter and what is wrong."""


def _urdf_root(text, what):
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise DisplayError(f"{what}: not well-formed XML ({exc})") from None
    if root.tag != "robot":
        raise DisplayError(f"{what}: not a URDF (its root element is <{root.tag}>, not <robot>)")
    return root


def visual_meshes(root):
    """The mesh filenames of the links' <visual> elements, in order (each once)."""
    seen = []
    for mesh in root.findall("./link/visual/geometry/mesh"):
        name = (mesh.get("filename") or "").strip()
        if name and name not in seen:
            seen.append(name)
    return seen


def _numbers(el, attr, default):
    text = el.get(attr) if el is not None else None
    if text is None:
        return default
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        return text
    return values


def _kinematics(root):
    joints = {}
    for j in root.findall("joint"):
        origin, axis = j.find("origin"), j.find("axis")
        parent, child, mimic = j.find("parent"), j.find("child"), j.find("mimic")
        joints[j.get("name")] = {
            "type": j.get("type"),
            "parent": parent.get("link") if parent is not None else None,
            "child": child.get("link") if child is not None else None,
            "origin xyz": _numbers(origin, "xyz", (0.0, 0.0, 0.0)),
            "origin rpy": _numbers(origin, "rpy", (0.0, 0.0, 0.0)),
            "axis": _numbers(axis, "xyz", (1.0, 0.0, 0.0)),
            "mimic": mimic.get("joint") if mimic is not None else None}
    return {l.get("name") for l in root.findall("link")}, joints


def _same(a, b):
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(math.isclose(x, y, rel_tol=0, abs_tol=1e-9) for x, y in zip(a, b))
    return a == b


def _shown(value):
    return " ".join(f"{v:g}" for v in value) if isinstance(value, tuple) else repr(value)


def kinematics_difference(display, robot):
    """None when the two URDF roots have the same links and joints (names, types, parents,
    children, origins, axes, mimics), else the first difference in words."""
    links_d, joints_d = _kinematics(display)
    links_r, joints_r = _kinematics(robot)
    for what, here, there in (("joint", joints_d.keys(), joints_r.keys()), ("link", links_d, links_r)):
        missing, extra = sorted(set(there) - set(here)), sorted(set(here) - set(there))
        if missing:
            return f"it has no {what} {', '.join(map(repr, missing))} (robot_description has)"
        if extra:
            return f"its {what} {', '.join(map(repr, extra))} is not in robot_description"
    for name in sorted(joints_r):
        for key, value in joints_r[name].items():
            if not _same(joints_d[name][key], value):
                return (f"joint {name!r}: {key} {_shown(joints_d[name][key])} here, {_shown(value)} in "
                        f"robot_description")
    return None


def cell_xacro(robot_root, find_package):
    """The xacro of the lfd_robots cell a robot_description was made from (robot name
    `<cell>_cell` -> lfd_robots/<cell>/urdf/<cell>_cell.xacro), or None."""
    name = robot_root.get("name") or ""
    if not re.fullmatch(r"[A-Za-z0-9_]+_cell", name):
        return None
    try:
        root = find_package("lfd_robots")
    except Exception:   # noqa: BLE001 - rospkg raises its own errors
        return None
    path = Path(root) / name[:-len("_cell")] / "urdf" / f"{name}.xacro"
    return path if path.is_file() else None


def resolve_file(ref, find_package, what):
    """A path or package://pkg/path as a file path; DisplayError naming `what` if absent."""
    text = str(ref)
    if text.startswith("package://"):
        pkg, _, rel = text[len("package://"):].partition("/")
        try:
            root = find_package(pkg)
        except Exception:   # noqa: BLE001
            raise DisplayError(f"{what} {text}: package {pkg!r} is not on ROS_PACKAGE_PATH") from None
        path = Path(root) / rel
    else:
        path = Path(text[len("file://"):] if text.startswith("file://") else text)
    if not path.is_file():
        raise DisplayError(f"{what} {text}: no such file ({path})")
    return path


def mesh_problem(meshes, find_package):
    """None when every mesh is a package:// URL of a file on ROS_PACKAGE_PATH, else why not
    (the first one that is not)."""
    missing_packages = []
    for uri in meshes:
        if not uri.startswith("package://"):
            return f"its mesh {uri} is not a package:// URL (the page loads meshes only from packages)"
        pkg, _, rel = uri[len("package://"):].partition("/")
        try:
            root = find_package(pkg)
        except Exception:   # noqa: BLE001
            if pkg not in missing_packages:
                missing_packages.append(pkg)
            continue
        if inside(root, urllib.parse.unquote(rel)) is None:
            return f"{uri}: no such file in {root}"
    if missing_packages:
        names = ", ".join(missing_packages)
        return (f"{'package' if len(missing_packages) == 1 else 'packages'} {names} "
                f"{'is' if len(missing_packages) == 1 else 'are'} not on ROS_PACKAGE_PATH (add the folder "
                f"that holds {'it' if len(missing_packages) == 1 else 'them'} for the vendor's meshes)")
    return None


def _packages(meshes):
    out = []
    for uri in meshes:
        pkg = uri[len("package://"):].partition("/")[0]
        if pkg not in out:
            out.append(pkg)
    return out


def choose_display(robot_description, find_package, visual_description=None, visual_xacro="auto",
                   expand=None):
    """(URDF text the page draws, info for config.json and the log). robot_description is
    the planner's URDF; visual_description a URDF text (~visual_description) or None;
    visual_xacro a xacro path or package:// URL expanded with use_meshes:=true, "auto" (the
    lfd_robots cell robot_description was made from, if any) or "" (none); expand(path,
    **args) expands a xacro. A given description that is no URDF, cannot be expanded or has
    other links or joints than robot_description raises DisplayError; one whose meshes are
    not all on ROS_PACKAGE_PATH is not drawn (info["reason"] says why)."""
    robot = _urdf_root(robot_description, "robot_description")
    own = visual_meshes(robot)

    def fallback(reason):
        # robot_description may carry the vendor's visual meshes itself (a generate_cell cell
        # made with the real meshes): then those are drawn
        drawn = any(pkg != "lfd_robots" for pkg in _packages(own)) and mesh_problem(own, find_package) is None
        if drawn:
            reason = (f"robot_description's own {len(own)} visual meshes of {', '.join(_packages(own))} "
                      f"(no other display description: {reason})")
        return robot_description, {"source": "robot_description", "meshes": len(own), "packages": _packages(own),
                                   "vendor_meshes": drawn, "reason": reason}

    if visual_description:
        what, text, strict = "~visual_description", visual_description, True
    else:
        mode = str(visual_xacro if visual_xacro is not None else "").strip()
        if mode.lower() in ("", "none", "false"):
            return fallback("~visual_xacro is off: the page draws robot_description")
        strict = mode.lower() != "auto"
        if strict:
            path = resolve_file(mode, find_package, "~visual_xacro")
        else:
            path = cell_xacro(robot, find_package)
            if path is None:
                return fallback(f"robot {robot.get('name')!r} is not an lfd_robots cell (no <cell>_cell.xacro to "
                                f"expand with use_meshes:=true; ~visual_xacro or ~visual_description name one)")
        what = f"{'~visual_xacro' if strict else 'the cell'} {path} with use_meshes:=true"
        if expand is None:
            from lfd_task_planner.description.model import expand_xacro as expand
        try:
            text = expand(path, use_meshes="true")
        except Exception as exc:   # noqa: BLE001 - RobotModelError: one line naming file and fix
            if strict:
                raise DisplayError(f"{what}: {exc}") from None
            return fallback(f"{what} does not expand: {exc}")
    try:
        display = _urdf_root(text, what)
        difference = kinematics_difference(display, robot)
        if difference:
            raise DisplayError(f"{what}: not the robot of robot_description: {difference}")
    except DisplayError as exc:
        if strict:
            raise
        return fallback(str(exc))
    meshes = visual_meshes(display)
    if meshes == own:
        return fallback(f"{what} has the same visual geometry as robot_description")
    problem = mesh_problem(meshes, find_package)
    if problem:
        return fallback(f"{what}: {problem}")
    return text, {"source": what, "meshes": len(meshes), "packages": _packages(meshes), "vendor_meshes": True,
                  "reason": f"{len(meshes)} visual meshes of {', '.join(_packages(meshes))} from {what}"}


def display_sentence(info):
    """One line for the log: what the page draws, and why."""
    if info["vendor_meshes"]:
        return (f"the page draws the robot with {info['reason']}; planning keeps robot_description's "
                f"collision geometry")
    meshes = "" if info["meshes"] is None else f" ({info['meshes']} visual meshes)"
    return f"the page draws robot_description{meshes}: {info['reason']}"


class DisplayDescription:
    """The display description, chosen once robot_description is there (callable
    robot_description() -> text or None); thread-safe. get() -> (text or None, info)."""

    def __init__(self, robot_description, choose, on_chosen=None):
        self.robot_description = robot_description
        self.choose = choose                # robot_description text -> (text, info)
        self.on_chosen = on_chosen          # (text, info) -> None, once (the node logs it)
        self._chosen = None
        self._lock = threading.Lock()

    def get(self, strict=False):
        """strict: a DisplayError is raised (the node's start), else robot_description is
        drawn and the reason is the error's."""
        with self._lock:
            if self._chosen is None:
                urdf = self.robot_description()
                if not urdf:
                    return None, {"source": None, "meshes": 0, "packages": [], "vendor_meshes": False,
                                  "reason": "no robot_description parameter in the node's namespace yet"}
                try:
                    self._chosen = self.choose(urdf)
                except DisplayError as exc:     # (robot_description came after the start): draw it, say why
                    if strict:
                        raise
                    self._chosen = (urdf, {"source": "robot_description", "meshes": None, "packages": [],
                                           "vendor_meshes": False, "reason": str(exc)})
                if self.on_chosen:
                    self.on_chosen(*self._chosen)
            return self._chosen


class WebTwinHttp:
    """http_handler(request, authenticated) for RosbridgeServer."""

    def __init__(self, config, robot_description, package_path, web_root=WEB_ROOT, token="", display=None):
        self.config = config                    # dict -> /config.json (callable or dict)
        self.robot_description = robot_description      # callable -> URDF text
        self.package_path = package_path        # callable pkg -> folder
        self.web_root = Path(web_root)
        self.token = token
        # what the page draws: a DisplayDescription, by default robot_description as it is
        self.display = display or DisplayDescription(robot_description, lambda urdf: choose_display(
            urdf, package_path, visual_xacro=""))
        self._urls = (None, set())
        self._lock = threading.Lock()

    def mesh_urls(self):
        """(package, path) of each visual mesh of the display description: the only package
        files served (with image files beside them)."""
        urdf = self.display.get()[0] or ""
        with self._lock:
            if self._urls[0] is urdf or self._urls[0] == urdf:
                return self._urls[1]
        try:
            meshes = visual_meshes(_urdf_root(urdf, "the display description")) if urdf else []
        except DisplayError:
            meshes = []
        urls = set()
        for uri in meshes:
            m = _PACKAGE_URL.fullmatch(uri)
            if m:
                urls.add((m.group(1), urllib.parse.unquote(m.group(2))))
        with self._lock:
            self._urls = (urdf, urls)
        return urls

    def _package_file(self, rest):
        pkg, _, rel = rest.partition("/")
        urls = self.mesh_urls()
        allowed = (pkg, rel) in urls
        if not allowed and rel.lower().endswith(MESH_TEXTURES):
            folder = os.path.dirname(rel)
            allowed = any(p == pkg and os.path.dirname(r) == folder for p, r in urls)
        if not allowed:
            return http_response(404, f"package://{pkg}/{rel} is not a visual mesh of the robot the page draws")
        try:
            root = self.package_path(pkg)
        except Exception:   # noqa: BLE001 - rospkg raises its own errors
            root = None
        full = inside(root, rel) if root else None
        if full is None:
            return http_response(404, f"package://{pkg}/{rel}: no such file")
        return http_response(200, full.read_bytes(), content_type(full), {"Cache-Control": "max-age=3600"})

    def __call__(self, request, authenticated):
        parts = urllib.parse.urlsplit(request.path)
        path = urllib.parse.unquote(parts.path)
        query = urllib.parse.parse_qs(parts.query)
        if not authenticated:
            return http_response(401, "this web twin needs its token: open the URL the node printed "
                                      "(it ends in ?token=...)")
        extra = {}
        if self.token and query.get("token"):
            extra["Set-Cookie"] = (f"{TOKEN_COOKIE}={urllib.parse.quote(self.token)}; Path=/; HttpOnly; "
                                   f"SameSite=Strict")
        if path in ("/", "/index.html"):
            full = inside(self.web_root, "index.html")
            page = {"Content-Security-Policy": "frame-ancestors 'none'", "X-Frame-Options": "DENY",
                    "Referrer-Policy": "no-referrer"}
            return http_response(200, full.read_bytes(), TYPES[".html"], {**extra, **page})
        if path == "/config.json":
            cfg = dict(self.config() if callable(self.config) else self.config)
            cfg["display"] = self.display.get()[1]
            cfg["visual_description"] = "/visual_description"
            return http_response(200, json.dumps(cfg), TYPES[".json"], extra)
        if path == "/visual_description":
            urdf = self.display.get()[0]
            if not urdf:
                return http_response(404, "no robot_description parameter in the node's namespace")
            return http_response(200, urdf, "application/xml; charset=utf-8", extra)
        if path == "/robot_description":
            urdf = self.robot_description()
            if not urdf:
                return http_response(404, "no robot_description parameter in the node's namespace")
            return http_response(200, urdf, "application/xml; charset=utf-8", extra)
        if path.startswith("/package/"):
            return self._package_file(path[len("/package/"):])
        for prefix in ("/app/", "/vendor/"):
            if path.startswith(prefix):
                full = inside(self.web_root, path.lstrip("/"))
                if full is None:
                    return http_response(404, f"{path}: not found" + (
                        " (run scripts/setup.sh: it fetches the JavaScript packages)" if prefix == "/vendor/"
                        else ""))
                cache = {"Cache-Control": "max-age=3600"} if prefix == "/vendor/" else {}
                return http_response(200, full.read_bytes(), content_type(full), {**extra, **cache})
        if path == "/favicon.ico":
            return http_response(204)
        return None
