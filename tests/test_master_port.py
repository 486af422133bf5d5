"""A master whose free port another master took first (two test workers, two demos) moves to
another port instead of joining the other one's graph."""
import xmlrpc.client

from lfd_demo.processes import RosMaster


def test_a_taken_port_gets_a_master_of_its_own(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    first = RosMaster(log_dir=tmp_path / "a").start()
    second = RosMaster(port=first.port, log_dir=tmp_path / "b")
    try:
        second.start(attempts=3)
        assert second.port != first.port
        assert xmlrpc.client.ServerProxy(second.uri).getPid("/t")[2] == second.proc.pid
        assert xmlrpc.client.ServerProxy(first.uri).getPid("/t")[2] == first.proc.pid
    finally:
        second.stop()
        first.stop()
