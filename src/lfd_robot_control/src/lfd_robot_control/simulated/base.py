"""What every simulated controller shares: a listening socket per port kind (bound to the
given host, 127.0.0.1 by default; port 0 = any free port, read back), its threads, a record
of what it received (JSON lines, for tests through the nodes), and a close() that stops
listening at once, closes the open connections and joins the threads."""
import json
import signal
import socket
import sys
import threading

from ..ros_industrial.connection import listen


class SimServer:
    def __init__(self, host, ports):
        self.host = host
        self.ports = {kind: int(port) for kind, port in ports.items()}
        self._listeners = {}
        self._threads = []
        self._stop = threading.Event()
        self._record_file = None
        self._record_lock = threading.Lock()

    def record_to(self, path):
        """Append every message write_record() is given to `path` as one JSON line (None: off)."""
        self._record_file = open(path, "a", buffering=1) if path else None

    def write_record(self, rec):
        if self._record_file is not None:
            with self._record_lock:
                self._record_file.write(json.dumps(rec, default=list) + "\n")

    def _listen(self):
        """Bind every port kind; the actual ports replace the 0s."""
        for kind in self.ports:
            s = listen(self.host, self.ports[kind])
            self.ports[kind] = s.getsockname()[1]
            self._listeners[kind] = s

    @property
    def motion_port(self):
        return self.ports["motion"]

    @property
    def state_port(self):
        return self.ports["state"]

    def _spawn(self, target, *args, name=None):
        t = threading.Thread(target=target, args=args, daemon=True, name=name)
        t.start()
        self._threads.append(t)
        return t

    def _open_connections(self):
        """The connections close() must close (subclasses say which)."""
        return []

    def close(self):
        self._stop.set()
        for s in self._listeners.values():
            try:
                s.shutdown(socket.SHUT_RDWR)        # stop listening now, even while select() holds it
            except OSError:
                pass
            s.close()
        for c in self._open_connections():
            c.close()
        for t in self._threads:
            t.join(timeout=2.0)
        if self._record_file is not None:
            with self._record_lock:
                self._record_file.close()
                self._record_file = None

    def wait(self):
        while not self._stop.wait(0.5):
            pass

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()

    def announcement(self):
        """The line that says where it serves (`listening motion=P state=P ...`)."""
        return "listening " + " ".join(f"{kind}={port}" for kind, port in self.ports.items())

    def serve_until_signalled(self):
        """The command-line life: signal handlers first (so an early SIGTERM is not fatal),
        listen, print announcement() on stdout, run until SIGINT or
        SIGTERM, close. Exit status 0, or 2 when a port cannot be bound."""
        done = threading.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: done.set())
        try:
            self.start()
        except OSError as exc:
            print(f"cannot listen on {self.host}: {exc}", file=sys.stderr)
            return 2
        print(self.announcement(), flush=True)
        while not done.wait(0.5):
            pass
        self.close()
        return 0


def float_list(text):
    """'0.1,0.2' -> [0.1, 0.2]; '' -> None (command-line joint lists)."""
    return [float(v) for v in text.split(",")] if text.strip() else None
