"""The tests' view of other processes (Linux /proc): which are below a pid, and whether one still runs."""
import os


def descendants(pid):
    """The pids of every process below pid, children first."""
    kids = []
    try:
        for task in os.listdir("/proc/%d/task" % pid):  # a child is listed under the thread that forked it
            with open("/proc/%d/task/%s/children" % (pid, task)) as fh:
                kids += [int(k) for k in fh.read().split()]
    except OSError:
        pass
    return [p for k in kids for p in [k] + descendants(k)]


def alive(pid):
    """Whether pid still runs: a zombie (ended, not yet reaped by whoever adopted it) counts as ended."""
    try:
        with open("/proc/%d/stat" % int(pid)) as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False
