"""Mutation testing of odeskin/core with mutmut: how many deliberate bugs the core tests catch.

    python bench/bench_mutation.py [--max-children 2] [--only odeskin/core/slicing.py]

Runs mutmut (a bench-only dependency) in a scratch copy of the project, so the checkout is
left alone, with the core tests (tests/core, no Blender) as the judges. Prints the score and
every surviving mutant's diff; `./run bench mutation` saves it as bench/results/mutation.md.
Slow (tens of minutes): not part of CI.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SETUP_CFG = """[mutmut]
source_paths = odeskin/core
pytest_add_cli_args_test_selection = tests/core
pytest_add_cli_args = -p no:cacheprovider -q
also_copy = odeskin/__init__.py
    pytest.ini
    bench
    sample_blends
"""


def run(cmd, cwd, **kw):
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, **kw)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-children", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--keep", action="store_true", help="keep the scratch copy (its path is printed)")
    ap.add_argument("--only", action="append", default=[],
                    help="mutate only these files (glob patterns, e.g. odeskin/core/slicing.py); repeatable")
    a = ap.parse_args(argv)
    mutmut = shutil.which("mutmut", path=str(Path(sys.executable).parent)) or shutil.which("mutmut")
    if mutmut is None:
        raise SystemExit("mutmut is not installed: python -m pip install mutmut")
    work = Path(tempfile.mkdtemp(prefix="odeskin-mutation-"))
    for part in ("odeskin", "tests/core", "tests/kit", "bench/fem.py", "bench/fem_dolfinx.py", "sample_blends/makehuman", "pytest.ini"):
        src = ROOT / part
        dst = work / part
        if src.is_dir():
            shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)
    cfg = SETUP_CFG + ("only_mutate =\n" + "".join(f"    {p}\n" for p in a.only) if a.only else "")
    (work / "setup.cfg").write_text(cfg)
    p = run([mutmut, "run", "--max-children", str(a.max_children)], work)
    if p.returncode != 0:
        print(p.stdout[-3000:], p.stderr[-3000:])
        raise SystemExit("mutmut run failed")
    res = run([mutmut, "results", "--all", "true"], work)
    status = {}
    for line in res.stdout.splitlines():
        m = re.match(r"\s*([\w.]+__mutmut_\d+): (.+)$", line)
        if m:
            status[m.group(1)] = m.group(2).strip()
    counts = {}
    for s in status.values():
        counts[s] = counts.get(s, 0) + 1
    killed = counts.get("killed", 0)
    judged = sum(v for k, v in counts.items() if k in ("killed", "survived", "timeout"))
    what = ", ".join(a.only) if a.only else "odeskin/core"
    print(f"### Mutation testing of {what} (mutmut, judged by tests/core)\n")
    print("| mutants | killed | survived | timeout | other | score (killed or timed out / judged) |")
    print("| --- | --- | --- | --- | --- | --- |")
    other = len(status) - judged
    print(f"| {len(status)} | {killed} | {counts.get('survived', 0)} | {counts.get('timeout', 0)} | "
          f"{other} | {100.0 * (killed + counts.get('timeout', 0)) / max(judged, 1):.1f} % |")
    by_module = {}
    for name, s in status.items():
        mod = name.split(".x_")[0] if ".x_" in name else name.rsplit(".", 1)[0]
        row = by_module.setdefault(mod, [0, 0])
        row[0] += 1
        row[1] += s == "survived"
    print("\n| module | mutants | survived |")
    print("| --- | --- | --- |")
    for mod in sorted(by_module):
        print(f"| {mod} | {by_module[mod][0]} | {by_module[mod][1]} |")
    survivors = sorted(n for n, s in status.items() if s == "survived")
    print(f"\n### Surviving mutants ({len(survivors)})\n")
    for name in survivors:
        d = run([mutmut, "show", name], work).stdout
        diff = "\n".join(l for l in d.splitlines() if l.startswith(("+", "-")) and not l.startswith(("+++", "---")))
        print(f"#### {name}\n\n```diff\n{diff}\n```\n")
    if a.keep:
        print(f"scratch copy: {work}")
    else:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
