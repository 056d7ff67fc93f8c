#!/usr/bin/env python3
"""Canonical text dump of every parquet file under DIR (sorted), dropping wall-clock columns."""
import sys, os, glob, pyarrow.parquet as pq
DROP = {"wall_time_s", "rtf", "real_time_factor", "wall_s", "git_rev", "host", "started", "finished"}
root = sys.argv[1]
files = sorted(glob.glob(os.path.join(root, "**", "*.parquet"), recursive=True))
for f in files:
    t = pq.read_table(f)
    cols = [c for c in t.column_names if c not in DROP]
    rel = os.path.relpath(f, root)
    # batch file names may carry timestamps/pids: key by table directory + row content
    d = os.path.dirname(rel)
    rows = t.select(cols).to_pylist()
    for r in rows:
        print(d, repr(sorted(r.items())))
