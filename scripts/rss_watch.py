#!/usr/bin/env python3
"""Follows the RSS of a process and of its descendants until it exits.

    scripts/rss_watch.py PID OUT.jsonl [EVERY_S]

Polls /proc every 0.1 s; writes one JSON line per process every EVERY_S
seconds (default 10) and one last line per process (`"last": true`) with
the values last seen before it exited: VmRSS (now) and VmHWM (the peak so
far, which for `npd run` includes the summary it computes at its very end,
up to the last 0.1 s). Each line: t (s since the start), pid, role
(`npd run`, `plant`, `controller`, `recorder`, or the command's name),
rss_kb, hwm_kb. Used by scripts/soak.sh and scripts/memory-bench.sh.
"""
import json
import os
import sys
import time


def status(pid):
    try:
        with open(f"/proc/{pid}/status") as f:
            text = f.read()
    except OSError:
        return None
    kb = {}
    for line in text.splitlines():
        k, _, v = line.partition(":")
        if k in ("VmRSS", "VmHWM"):
            kb[k] = int(v.split()[0])
    return kb if "VmRSS" in kb else None


def role(pid):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            argv = f.read().split(b"\0")
    except OSError:
        return "?"
    words = [a.decode(errors="replace") for a in argv if a]
    if len(words) >= 2 and os.path.basename(words[0]) == "npd":
        return "npd run" if words[1] == "run" else words[1]
    return os.path.basename(words[0]) if words else "?"


def children(pid):
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                rest = f.read().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(rest[1]) == pid:
            out.append(int(d))
    return out


def tree(pid):
    todo, seen = [pid], []
    while todo:
        p = todo.pop()
        seen.append(p)
        todo.extend(children(p))
    return seen


def main():
    pid, path = int(sys.argv[1]), sys.argv[2]
    every = float(sys.argv[3]) if len(sys.argv) > 3 else 10.0
    t0 = time.monotonic()
    last = {}
    next_write = 0.0
    polls = 0
    with open(path, "w") as out:
        while os.path.exists(f"/proc/{pid}"):
            now = time.monotonic() - t0
            # The tree is listed once a second; the known processes every poll.
            pids = tree(pid) if polls % 10 == 0 else list(last) or [pid]
            polls += 1
            for p in pids:
                s = status(p)
                if s is None:
                    continue
                last[p] = {"t": round(now, 2), "pid": p, "role": last.get(p, {}).get("role") or role(p),
                           "rss_kb": s["VmRSS"], "hwm_kb": s.get("VmHWM", s["VmRSS"])}
                if now >= next_write:
                    out.write(json.dumps(last[p]) + "\n")
            if now >= next_write:
                out.flush()
                next_write = now + every
            time.sleep(0.1)
        for v in last.values():
            out.write(json.dumps({**v, "last": True}) + "\n")


if __name__ == "__main__":
    main()
