"""Which pages may connect to the web twin, and how (issue 21, item 1): the cases listed in
docs/web_twin.md ("Which pages may connect, and how", the access-cases list) are run as
they are written against two real web twins started with rosrun (recorder profile without
a token, operator profile with one); pages from another local port and from a look-alike
host name in headless Chromium are refused for both, also once the browser holds the
operator twin's cookie, while the twin's own page connects. The Host / Origin parsing is
fuzzed (Hypothesis)."""
import http.client
import http.server
import json
import re
import shutil
import socket
import threading
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from lfd_bridge.web_access import AccessPolicy, normalize_origin, parse_host
from lfd_task_planner.description.model import expand_xacro
from polling import bound_port, wait_until

websockets_sync = pytest.importorskip("websockets.sync.client")

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs/web_twin.md"
ALLOWED = "http://allowed.example:8000"
EVIL = "127.0.0.1.evil.example"


# -- the rules, without ROS -------------------------------------------------------------------
@settings(max_examples=300, deadline=None)
@given(st.text(max_size=60), st.text(max_size=60), st.text(max_size=40))
def test_checks_never_raise_and_refuse_what_is_not_exact(host, origin, suffix):
    policy = AccessPolicy("127.0.0.1", 8080, "s3cret", allowed_origins=[ALLOWED])
    parse_host(host)
    normalize_origin(origin)
    verdict = policy.check("/?" + suffix, {"Host": host, "Origin": origin}, websocket=True)
    assert verdict is None or verdict[0] in (400, 401, 403)
    # anything that merely starts like the twin's origin is not it
    own = "http://127.0.0.1:8080"
    if own + suffix != own and (own + suffix).lower() != own:
        assert not policy.own_origin(own + suffix, "127.0.0.1:8080")
        assert not policy.origin_ok("http://127.0.0.1" + suffix, "127.0.0.1:8080") or \
            ("http://127.0.0.1" + suffix).lower() == own
    assert not policy.host_ok("127.0.0.1." + suffix + ":8080") or suffix == ""      # a trailing dot


def test_rules_by_example():
    p = AccessPolicy("127.0.0.1", 8080, allowed_hosts=["twin.lab.example:443"], allowed_origins=[ALLOWED])
    assert p.host_ok("127.0.0.1:8080") and p.host_ok("localhost:8080") and p.host_ok("[::1]:8080")
    assert p.host_ok("LOCALHOST.:8080") and p.host_ok("twin.lab.example:443")
    for bad in ("127.0.0.1:8081", "127.0.0.1", f"{EVIL}:8080", "localhost.evil.example:8080", "twin.lab.example:8080",
                "127.0.0.1:8080@evil", "", "127.0.0.1:99999"):
        assert not p.host_ok(bad), bad
    assert p.origin_ok("http://127.0.0.1:8080", "127.0.0.1:8080")
    assert not p.origin_ok("http://127.0.0.1:8080", "localhost:8080")        # not the Host it was sent to
    assert p.origin_ok("HTTP://ALLOWED.example:8000", "127.0.0.1:8080") and p.origin_ok(None, "127.0.0.1:8080")
    for bad in ("http://127.0.0.1:3000", f"http://{EVIL}:8080", "http://allowed.example", "null",
                "http://allowed.example:8000/x", "https://allowed.example:8000"):
        assert not p.origin_ok(bad, "127.0.0.1:8080"), bad
    wild = AccessPolicy("0.0.0.0", 8080)
    assert wild.host_ok("192.168.1.20:8080") and wild.host_ok(f"{socket.gethostname()}:8080")
    assert not wild.host_ok(f"{EVIL}:8080")
    with pytest.raises(ValueError, match="is not an origin"):
        AccessPolicy("127.0.0.1", 1, allowed_origins=["http://x.example/path"])
    with pytest.raises(ValueError, match="allowed_hosts"):
        AccessPolicy("127.0.0.1", 1, allowed_hosts=["a b"])


# -- two real twins ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def twins(ros_master, rospy_client):
    from lfd_demo.processes import Node
    rospy = rospy_client
    rospy.set_param("/wa/robot_description", expand_xacro(REPO / "robots/gp8/urdf/gp8_cell.xacro"))
    common = ["__ns:=/wa", "_port:=0", "_recording_services:=false", f"_allowed_origins:=[{ALLOWED}]"]
    nodes = {"recorder": Node(ros_master, "lfd_bridge", "web_twin_node", common + ["__name:=wa_rec"], name="wa_rec"),
             "operator": Node(ros_master, "lfd_bridge", "web_twin_node",
                              common + ["__name:=wa_op", "_profile:=operator", "_token:=s3cret"], name="wa_op")}
    for n in nodes.values():
        n.start()
    try:
        ports = {}
        for key, n in nodes.items():
            name = "wa_rec" if key == "recorder" else "wa_op"
            n.wait_for_service(f"/wa/{name}/ready", timeout=60)
            ports[key] = bound_port(rospy, f"wa/{name}", n)
        yield {"ports": ports, "token": {"recorder": "", "operator": "s3cret"}, "nodes": nodes}
    finally:
        for n in nodes.values():
            n.stop()


def doc_cases():
    text = DOC.read_text()
    block = text.split("<!-- access-cases:", 1)[1].split("<!-- /access-cases -->", 1)[0]
    rows = [ln[2:].split(" | ") for ln in block.splitlines() if ln.startswith("- ")]
    assert len(rows) >= 15 and all(len(r) == 5 for r in rows), rows
    return rows


def expected(answer, has_token):
    m = re.fullmatch(r"(\d+) with a token, else (\d+)", answer)
    return int(m.group(1) if has_token else m.group(2)) if m else int(answer)


def attempt(kind, port, other, token, host, origin, credential):
    fill = lambda s: s.replace("<port>", str(port)).replace("<other>", str(other))  # noqa: E731
    host, origin = fill(host), None if origin == "none" else fill(origin)
    query = f"?token={token}" if credential == "token" and token else ""
    headers = {"Cookie": f"lfd_token={token or 'x'}"} if credential == "cookie" else {}
    if kind == "WebSocket":
        from websockets.exceptions import InvalidStatus
        try:
            sock = socket.create_connection(("127.0.0.1", port), timeout=10)
            with websockets_sync.connect(f"ws://{host}/{query}", sock=sock, origin=origin, open_timeout=10,
                                         additional_headers=headers) as ws:
                ws.send(json.dumps({"op": "call_service", "id": "t", "service": "/rosapi/get_time"}))
                assert json.loads(ws.recv(timeout=10))["result"] is True
                return 101
        except InvalidStatus as exc:
            return exc.response.status_code
    path = kind.split()[1]
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    conn.request("GET", path + query, headers={"Host": host, **({"Origin": origin} if origin else {}), **headers})
    status = conn.getresponse().status
    conn.close()
    return status


def test_the_documented_cases(twins):
    other = twins["ports"]["recorder"] + 1
    rows = doc_cases()
    for profile, port in twins["ports"].items():
        token = twins["token"][profile]
        for kind, host, origin, credential, answer in rows:
            got = attempt(kind, port, other, token, host, origin, credential)
            assert got == expected(answer, bool(token)), (profile, kind, host, origin, credential, answer, got)


# -- the browser -------------------------------------------------------------------------------
ATTACK = """<!doctype html><title>another page</title><body><pre id=out>running</pre><script>
const q = new URLSearchParams(location.search), target = `${q.get('host')}:${q.get('port')}`;
const out = {ws: 'pending'};
window.result = out;
const show = () => { document.getElementById('out').textContent = JSON.stringify(out, null, 1); };
try {
  const ws = new WebSocket(`ws://${target}/`);
  ws.onopen = () => { out.ws = 'open'; ws.send(JSON.stringify({op: 'call_service', id: 'm',
    service: `${q.get('ns')}/joint_path_command`, args: {}})); show(); };
  ws.onmessage = (e) => { out.answer = e.data; show(); };
  ws.onerror = () => { if (out.ws !== 'open') out.ws = 'refused'; show(); };
  ws.onclose = (e) => { out.closed = e.code; show(); };
} catch (e) { out.ws = 'threw ' + e; }
fetch(`http://${target}/config.json`, {credentials: 'include'}).then(r => r.text())
  .then(t => { out.config = t; show(); }).catch(() => { out.config = 'unreadable'; show(); });
</script>"""


@pytest.fixture(scope="module")
def attacker():
    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            body = ATTACK.encode()
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield server.server_address[1]
    server.shutdown()


@pytest.fixture(scope="module")
def browser():
    if not shutil.which("chromium") or not shutil.which("chromedriver"):
        pytest.skip("chromium or chromedriver is not installed (scripts/setup.sh installs both)")
    from selenium import webdriver
    from selenium.common.exceptions import WebDriverException
    from selenium.webdriver.chrome.service import Service
    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium")
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=900,600",
                f"--host-resolver-rules=MAP {EVIL} 127.0.0.1"):
        options.add_argument(arg)
    try:
        driver = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=options)
    except WebDriverException as exc:
        pytest.skip(f"chromium cannot start here: {exc.msg}")
    driver.set_script_timeout(20)
    try:
        yield driver
    finally:
        driver.quit()


def _result(browser):
    assert wait_until(lambda: (browser.execute_script("return window.result") or {}).get("ws") != "pending"
                      and "config" in (browser.execute_script("return window.result") or {}), 15)
    return browser.execute_script("return window.result")


def test_pages_of_other_origins_are_refused_in_chromium(twins, attacker, browser, tmp_path):
    shots = []
    for profile, port in twins["ports"].items():
        token = twins["token"][profile]
        # the twin's own page connects (and, with a token, the browser now holds its cookie)
        browser.get(f"http://127.0.0.1:{port}/" + (f"?token={token}" if token else ""))
        own = browser.execute_async_script(
            "const done = arguments[0], ws = new WebSocket(`ws://${location.host}/`);"
            "ws.onopen = () => ws.send(JSON.stringify({op: 'call_service', id: 'o', service: '/rosapi/get_time'}));"
            "ws.onmessage = (e) => { done(JSON.parse(e.data).result); ws.close(); };"
            "ws.onerror = () => done('refused');")
        assert own is True, (profile, own)
        if token:
            assert any(c["name"] == "lfd_token" for c in browser.get_cookies())
        # pages of another local port and of a look-alike name: refused
        for page_host in ("127.0.0.1", EVIL):
            browser.get(f"http://{page_host}:{attacker}/?host=127.0.0.1&port={port}&ns=/wa")
            got = _result(browser)
            assert got["ws"] == "refused" and "answer" not in got, (profile, page_host, got)
            assert got["config"] == "unreadable", (profile, page_host, got)
            shot = tmp_path / f"{profile}_from_{page_host}.png"
            browser.save_screenshot(str(shot))
            shots.append(shot)
        # DNS rebinding: the look-alike name on the twin's own port gets 403 for the page,
        # and the WebSocket of that origin is refused too
        browser.get(f"http://{EVIL}:{port}/")
        assert "is not served here" in browser.find_element("tag name", "body").text
        rebound = browser.execute_async_script(
            "const done = arguments[0], ws = new WebSocket(`ws://${location.host}/`);"
            "ws.onopen = () => done('open'); ws.onerror = () => done('refused');")
        assert rebound == "refused", profile
        shot = tmp_path / f"{profile}_rebinding.png"
        browser.save_screenshot(str(shot))
        shots.append(shot)
    print("screenshots:", *shots)
    assert all(s.stat().st_size > 1000 for s in shots)
