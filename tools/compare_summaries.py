#!/usr/bin/env python3
"""Compare two fbilc summary.json files key by key.

Usage:
    python3 tools/compare_summaries.py OLD.json NEW.json [--rtol 1e-12] [--strings]
    python3 tools/compare_summaries.py OLD_DIR NEW_DIR [...]   # every */summary.json

Every number present in both files must agree to the relative tolerance
(`|a - b| <= rtol * max(|a|, |b|)`, exact for zero); a number that is in one
file only, or a number that became null (or the reverse), is a difference.
Keys added in NEW are listed as additions (the summary is a contract: add,
never rename), keys missing from NEW are differences. Strings (warnings,
labels) are compared only with --strings. Exit code 0 when every number
agrees, 1 otherwise.

Only the standard library is used, so the script runs anywhere Python does.
"""

import json
import math
import os
import sys


def walk(a, b, path, rtol, strings, out):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in a:
            if k not in b:
                out["missing"].append(f"{path}.{k}")
            else:
                walk(a[k], b[k], f"{path}.{k}", rtol, strings, out)
        for k in b:
            if k not in a:
                out["added"].append(f"{path}.{k}")
        return
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out["diff"].append(f"{path}: length {len(a)} -> {len(b)}")
        for i, (x, y) in enumerate(zip(a, b)):
            walk(x, y, f"{path}[{i}]", rtol, strings, out)
        return
    num = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)
    if num(a) and num(b):
        out["numbers"] += 1
        fa, fb = float(a), float(b)
        if fa == fb or (math.isnan(fa) and math.isnan(fb)):
            return
        scale = max(abs(fa), abs(fb))
        rel = abs(fa - fb) / scale
        out["worst"] = max(out["worst"], rel)
        if rel > rtol:
            out["diff"].append(f"{path}: {a!r} -> {b!r} (relative {rel:.3e})")
        return
    if num(a) or num(b):
        out["diff"].append(f"{path}: {a!r} -> {b!r}")
        return
    if isinstance(a, str) and isinstance(b, str):
        if strings and a != b:
            out["strings"].append(f"{path}: {a!r} -> {b!r}")
        return
    if a != b and not (isinstance(a, str) or isinstance(b, str)):
        out["diff"].append(f"{path}: {a!r} -> {b!r}")


def compare(old, new, rtol, strings):
    with open(old) as f:
        a = json.load(f)
    with open(new) as f:
        b = json.load(f)
    out = {"diff": [], "missing": [], "added": [], "strings": [], "numbers": 0, "worst": 0.0}
    walk(a, b, "", rtol, strings, out)
    return out


def report(name, out):
    ok = not out["diff"] and not out["missing"]
    print(
        f"{name}: {out['numbers']} numbers compared, worst relative difference "
        f"{out['worst']:.3e}, {len(out['diff'])} differences, {len(out['missing'])} keys missing, "
        f"{len(out['added'])} keys added -> {'OK' if ok else 'DIFFERENT'}"
    )
    for line in out["diff"][:40] + [f"missing {m}" for m in out["missing"][:40]]:
        print("   ", line)
    for line in out["added"][:20]:
        print("    added", line)
    for line in out["strings"][:40]:
        print("    string", line)
    return ok


def main(argv):
    args = [a for a in argv if not a.startswith("--")]
    rtol = 1e-12
    if "--rtol" in argv:
        rtol = float(argv[argv.index("--rtol") + 1])
        args.remove(argv[argv.index("--rtol") + 1])
    strings = "--strings" in argv
    if len(args) != 2:
        print(__doc__)
        return 2
    old, new = args
    pairs = []
    if os.path.isdir(old):
        for d in sorted(os.listdir(old)):
            p = os.path.join(old, d, "summary.json")
            q = os.path.join(new, d, "summary.json")
            if os.path.isfile(p):
                pairs.append((d, p, q))
    else:
        pairs.append((os.path.basename(new), old, new))
    ok = True
    for name, p, q in pairs:
        if not os.path.isfile(q):
            print(f"{name}: {q} is missing -> DIFFERENT")
            ok = False
            continue
        ok &= report(name, compare(p, q, rtol, strings))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
