"""The web twin's HTTP side, on the rosbridge endpoint's port (lfd_bridge.rosbridge): plain
GET requests get the page, its scripts, the vendored three.js (src/lfd_bridge/web/vendor,
fetched by scripts/setup.sh from the npm registry), the robot description and the meshes
it names; WebSocket upgrades on the same port are the rosbridge protocol.

    /                      the page (web/index.html); with a token, ?token= sets a cookie
    /app/..., /vendor/...  files under web/
    /config.json           namespace, rights (may it plan, execute), task origin and name
    /robot_description     the URDF (the node's robot_description parameter)
    /package/<pkg>/<path>  a mesh of the URDF's package:// URLs (only those, and image
                           files beside them: no other file of any package is served)

Before a request gets here, the server checked its Host, Origin and token
(lfd_bridge.web_access): with a token set, every request must carry it (?token= or the
cookie the page sets); without it the answer is 401 with what to add to the URL. The page
may not be framed by other pages (frame-ancestors 'none'), and it sends no Referer.
"""
import json
import mimetypes
import os
import re
import threading
import urllib.parse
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


class WebTwinHttp:
    """http_handler(request, authenticated) for RosbridgeServer."""

    def __init__(self, config, robot_description, package_path, web_root=WEB_ROOT, token=""):
        self.config = config                    # dict -> /config.json (callable or dict)
        self.robot_description = robot_description      # callable -> URDF text
        self.package_path = package_path        # callable pkg -> folder
        self.web_root = Path(web_root)
        self.token = token
        self._urls = (None, set())
        self._lock = threading.Lock()

    def mesh_urls(self):
        urdf = self.robot_description() or ""
        with self._lock:
            if self._urls[0] is urdf or self._urls[0] == urdf:
                return self._urls[1]
        urls = {(m.group(1), urllib.parse.unquote(m.group(2))) for m in _PACKAGE_URL.finditer(urdf)}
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
            return http_response(404, f"package://{pkg}/{rel} is not a mesh of the robot description")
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
            cfg = self.config() if callable(self.config) else self.config
            return http_response(200, json.dumps(cfg), TYPES[".json"], extra)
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
