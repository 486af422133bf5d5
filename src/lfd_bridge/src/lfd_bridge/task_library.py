"""The task library: a folder of MTDF files, one per task name, each with the recorder's
event log next to it when the task was recorded.

    <folder>/<name>.mtdf.yaml       the task
    <folder>/<name>.events.jsonl    its event log (lfd_bridge.event_log), optional

Writes are atomic: the text goes into a temporary file in the same folder, is flushed to
disk and then renamed into place (os.replace), or, when an existing task must not be
replaced, hard-linked into place (which fails if the name exists, also against another
process racing for it). Readers never see a partial file.
"""
import os
import re
import tempfile
import threading
from dataclasses import dataclass

import yaml

MTDF_SUFFIX = ".mtdf.yaml"
LOG_SUFFIX = ".events.jsonl"
NAME_RULE = "letters, digits, space, _ . - (at most 100, not starting with . or a space)"
_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9 _.\-]{0,99}$")


class LibraryError(ValueError):
    """A task name or library operation is refused; the text says why."""


def check_name(name):
    if not isinstance(name, str) or not _NAME.match(name) or name.endswith(" ") or name.endswith("."):
        raise LibraryError(f"task name {name!r} is not allowed ({NAME_RULE})")
    return name


def default_folder():
    """$ROS_HOME/lfd_tasks (ROS_HOME defaults to ~/.ros)."""
    home = os.environ.get("ROS_HOME") or os.path.join(os.path.expanduser("~"), ".ros")
    return os.path.join(home, "lfd_tasks")


def write_atomic(path, text, overwrite=True):
    """Write text to path atomically; with overwrite False an existing path is an error
    (FileExistsError)."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".part", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        if overwrite:
            os.replace(tmp, path)
        else:
            os.link(tmp, path)
            os.unlink(tmp)
        tmp = None
        _fsync_dir(folder)
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    return path


def _fsync_dir(folder):
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@dataclass
class TaskInfo:
    name: str
    path: str
    modified: float
    keyframes: int      # -1 when the file is not an MTDF mapping with a keyframes list


class TaskLibrary:
    def __init__(self, folder=None):
        self.folder = os.path.abspath(os.path.expanduser(folder or default_folder()))
        os.makedirs(self.folder, exist_ok=True)
        self._lock = threading.Lock()

    def path(self, name):
        return os.path.join(self.folder, check_name(name) + MTDF_SUFFIX)

    def log_path(self, name):
        return os.path.join(self.folder, check_name(name) + LOG_SUFFIX)

    def exists(self, name):
        return os.path.exists(self.path(name))

    def save(self, name, mtdf_text, event_log=None, overwrite=False):
        """Store a task (and its event log, if any); returns the MTDF path."""
        path, log_path = self.path(name), self.log_path(name)
        with self._lock:
            if not overwrite and os.path.exists(path):
                raise LibraryError(f"a task named '{name}' is already in the library {self.folder} "
                                   f"(set overwrite to replace it)")
            if event_log:
                write_atomic(log_path, event_log)
            elif os.path.exists(log_path):
                os.unlink(log_path)             # a log of the replaced task would mislead
            try:
                write_atomic(path, mtdf_text, overwrite=overwrite)
            except FileExistsError:
                if event_log:
                    os.unlink(log_path)
                raise LibraryError(f"a task named '{name}' appeared in the library meanwhile") from None
        return path

    def fetch(self, name):
        try:
            with open(self.path(name), encoding="utf-8") as f:
                return f.read()
        except FileNotFoundError:
            raise LibraryError(f"no task named '{name}' in the library {self.folder}") from None

    def event_log(self, name):
        try:
            with open(self.log_path(name), encoding="utf-8") as f:
                return f.read()
        except FileNotFoundError:
            return ""

    def delete(self, name):
        path, log_path = self.path(name), self.log_path(name)
        with self._lock:
            try:
                os.unlink(path)
            except FileNotFoundError:
                raise LibraryError(f"no task named '{name}' in the library {self.folder}") from None
            if os.path.exists(log_path):
                os.unlink(log_path)
            _fsync_dir(self.folder)

    def list(self):
        out = []
        for entry in sorted(os.listdir(self.folder)):
            if not entry.endswith(MTDF_SUFFIX) or entry.startswith("."):
                continue
            name = entry[:-len(MTDF_SUFFIX)]
            path = os.path.join(self.folder, entry)
            modified, keyframes = 0.0, -1
            try:
                modified = os.path.getmtime(path)
                with open(path, encoding="utf-8") as f:
                    data = yaml.safe_load(f)
                keyframes = len(data["keyframes"]) if isinstance(data, dict) and \
                    isinstance(data.get("keyframes"), list) else -1
            except FileNotFoundError:
                continue                        # deleted meanwhile
            except (OSError, yaml.YAMLError):
                keyframes = -1
            out.append(TaskInfo(name, path, modified, keyframes))
        return out
