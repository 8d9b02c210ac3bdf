"""Print a file of a colro run or study without its wall-clock parts.

JSON: keys named like a time dropped at any depth. CSV: columns named
like one dropped.
Used by .ci/same-bytes.
"""

import csv
import io
import json
import re
import sys

TIMED = re.compile(r"(^wall_s$|_us$|_ms$|^wall|_time_|^time_)")


def strip(v):
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if not TIMED.search(k)}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v


def main(path):
    data = open(path, "rb").read()
    out = sys.stdout
    if path.endswith(".json"):
        out.write(json.dumps(strip(json.loads(data)), sort_keys=False))
    elif path.endswith(".csv"):
        rows = list(csv.reader(io.StringIO(data.decode())))
        keep = [i for i, h in enumerate(rows[0]) if not TIMED.search(h)] if rows else []
        w = csv.writer(out, lineterminator="\n")
        for r in rows:
            w.writerow([r[i] for i in keep])
    else:
        raise SystemExit(f"{path}: neither JSON nor CSV")


main(sys.argv[1])
