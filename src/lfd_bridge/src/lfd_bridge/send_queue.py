"""The bounded per-client send queue.

Items are tuples of byte strings (one frame, or a command frame with its payload frame,
sent together so nothing interleaves). Topic messages are droppable: when a client falls
behind past `max_messages` queued topic messages or `max_bytes` of them, the oldest topic
messages are dropped first (the newest is always kept). Everything else (service
responses, requests to client services, handshake, logs) is never dropped; those are
bounded by the bridge's limits on calls in flight instead.
"""
import collections
import threading
import time


class QueueOverflow(Exception):
    """The never-dropped backlog is above its limit: the client does not read."""


class _Item:
    __slots__ = ("parts", "size", "droppable", "dead")

    def __init__(self, parts, droppable):
        self.parts = parts
        self.size = sum(len(p) for p in parts)
        self.droppable = droppable
        self.dead = False


class SendQueue:
    def __init__(self, max_messages=1000, max_bytes=64 * 1024 * 1024, max_reliable_bytes=512 * 1024 * 1024):
        self.max_messages = max(1, int(max_messages))
        self.max_bytes = max(1, int(max_bytes))
        self.max_reliable_bytes = max(1, int(max_reliable_bytes))
        self._reliable_bytes = 0
        self._live = 0                      # items queued and not dropped
        self._items = collections.deque()
        self._topic_items = collections.deque()     # the droppable ones, oldest first
        self._topic_bytes = 0
        self._cond = threading.Condition()
        self._closed = False
        self.dropped = 0            # topic messages dropped
        self.dropped_bytes = 0
        self.queued = 0             # items ever queued
        self.high_water = 0         # most items queued at once

    def __len__(self):
        return self._live

    @property
    def closed(self):
        return self._closed

    def put(self, parts, droppable=False):
        """Queue one item (tuple of bytes-like). False when the queue is closed;
        QueueOverflow when a never-dropped item would pass max_reliable_bytes."""
        item = _Item(tuple(parts), droppable)
        with self._cond:
            if self._closed:
                return False
            if not droppable:
                if self._reliable_bytes + item.size > self.max_reliable_bytes and self._reliable_bytes:
                    raise QueueOverflow(f"{self._reliable_bytes} bytes of responses and messages are waiting "
                                        f"for the client")
                self._reliable_bytes += item.size
            self._items.append(item)
            self._live += 1
            self.queued += 1
            if droppable:
                self._topic_items.append(item)
                self._topic_bytes += item.size
                while len(self._topic_items) > 1 and (len(self._topic_items) > self.max_messages
                                                      or self._topic_bytes > self.max_bytes):
                    old = self._topic_items.popleft()
                    old.dead = True
                    old.parts = None
                    self._live -= 1
                    self._topic_bytes -= old.size
                    self.dropped += 1
                    self.dropped_bytes += old.size
            self.high_water = max(self.high_water, len(self._items))
            self._cond.notify()
        return True

    def put_front(self, parts):
        """The rest of a partly sent frame: first in line, never dropped."""
        item = _Item(tuple(parts), False)
        with self._cond:
            self._items.appendleft(item)
            self._live += 1
            self._reliable_bytes += item.size
            self._cond.notify()

    def empty(self):
        return self._live == 0

    def wait(self, timeout):
        """True as soon as an item is queued or the queue is closed (False on timeout)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                while self._items and self._items[0].dead:
                    self._items.popleft()
                if self._items or self._closed:
                    return True
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._cond.wait(remaining)

    def get(self, timeout=None):
        """The oldest live item's parts; None on timeout or when closed and empty."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while True:
                while self._items and self._items[0].dead:
                    self._items.popleft()
                if self._items:
                    item = self._items.popleft()
                    self._live -= 1
                    if item.droppable:
                        # it is the oldest droppable one still alive
                        while self._topic_items and self._topic_items[0] is not item:
                            self._topic_items.popleft()
                        if self._topic_items:
                            self._topic_items.popleft()
                        self._topic_bytes -= item.size
                    else:
                        self._reliable_bytes -= item.size
                    return item.parts
                if self._closed:
                    return None
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None
                self._cond.wait(remaining)

    def close(self):
        """No more puts; get() drains what is queued, then returns None."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def clear(self):
        with self._cond:
            self._items.clear()
            self._live = 0
            self._topic_items.clear()
            self._topic_bytes = 0
            self._reliable_bytes = 0
            self._cond.notify_all()
