"""A child's printed lines are kept as a bounded tail (issue 21: `Child.lines` grew without
end for a vehicle left running), indexed as if all were kept so `since` offsets still work."""

from __future__ import annotations

import re
import sys

import pytest

from gcs_tools.launch.stack import Child, Tail


def test_tail_keeps_the_last_lines_and_counts_them_all():
    t = Tail(keep=3)
    for i in range(5):
        t.append(f"l{i}")
    assert len(t) == 5 and t.dropped == 2
    assert list(t) == ["l2", "l3", "l4"] and list(reversed(t)) == ["l4", "l3", "l2"]
    assert t[-1] == "l4" and t[2] == "l2" and t[-2:] == ["l3", "l4"]
    assert t[3:] == ["l3", "l4"] and t[0:] == ["l2", "l3", "l4"] and t[5:] == []
    with pytest.raises(IndexError):
        t[1]  # dropped


def test_a_child_that_prints_without_end_keeps_ten_thousand_lines_and_its_offsets():
    # GIVEN a child printing 25 000 lines, then a marker
    child = Child("printer", [sys.executable, "-c",
                              "import sys\nfor i in range(25000): print(i)\nprint('marker', flush=True)\n"
                              "sys.stdin.readline()\nprint('after', flush=True)"], echo=False, stdin=True)
    try:
        assert child.wait_line(re.compile("^marker$"), 30.0)
        # THEN only the last 10 000 are held, but len counts all and a since offset still works
        assert len(child.lines) == 25_001 and len(list(child.lines)) == 10_000
        assert child.lines[-2:] == ["24999", "marker"]
        since = child.send("go")
        assert since == 25_001
        assert child.wait_line(re.compile("^after$"), 30.0, since=since)
        assert not child.wait_line(re.compile("^marker$"), 0.0, since=since)  # not found again after since
    finally:
        child.stop()


def test_a_tail_can_be_read_while_its_reader_thread_appends():
    import threading

    t = Tail(keep=1000)
    done = threading.Event()

    def write() -> None:
        for i in range(200_000):
            t.append(str(i))
        done.set()

    writer = threading.Thread(target=write)
    writer.start()
    reads = 0
    while not done.is_set() and reads < 100_000:  # iterating a deque mutated meanwhile raised
        assert all(line.isdigit() for line in t)
        assert len(t[-3:]) <= 3
        reads += 1
    writer.join(30.0)
    assert reads > 0 and len(t) == 200_000 and t[-1] == "199999"
