"""Waiting for a condition in tests without sleeping longer than needed."""
import time


def wait_for(cond, timeout=5.0, step=0.005):
    """True as soon as cond() holds, False when `timeout` seconds passed first."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(step)
    return False
