"""Mutation testing of a module on the Blender side, judged by its tests in real Blender.

    python bench/bench_mutation_blender.py [--module odeskin/drive.py]
        [--judges tests/blender/test_character.py] [--workers 2]

mutmut's own runner swaps mutants in and out inside one test process, which cannot reach the
add-on the Blender tests install from its zip.  This runner takes mutmut's mutants (the same
operators as bench_mutation.py, on the module's functions), writes each into a scratch copy
of the project, and runs the judges there in a fresh process: a mutant is killed when they
fail, timed out when they take three times as long as on the unmutated code.  Prints the
score and every survivor's diff.  Slow (each mutant is a Blender test run): not part of CI.
"""
from __future__ import annotations

import argparse
import difflib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COPY = ("odeskin", "tests", "tools", "sample_blends", "pytest.ini", "blender_manifest.toml", "__init__.py")


def mutants(module: str):
    """(name, mutated source) for each of mutmut's mutations inside a function of the module."""
    from mutmut.mutation.file_mutation import create_mutations, deep_replace
    code = (ROOT / module).read_text()
    cwd = os.getcwd()
    cfg = Path(tempfile.mkdtemp(prefix="odeskin-mutmut-cfg-"))
    (cfg / "setup.cfg").write_text(f"[mutmut]\nsource_paths = {Path(module).parent}\n")
    os.chdir(cfg)  # mutmut reads its configuration from the working directory
    try:
        tree, found, _, _ = create_mutations(module, code)
    finally:
        os.chdir(cwd)
        shutil.rmtree(cfg, ignore_errors=True)
    count = {}
    for m in found:
        f = m.contained_by_top_level_function
        if f is None:
            continue  # module-level constants: mutmut does not mutate them either
        name = f.name.value
        count[name] = count.get(name, 0) + 1
        yield f"{name}__{count[name]}", deep_replace(tree, m.original_node, m.mutated_node).code


def scratch() -> Path:
    # a folder with a name Python can import: the project's own __init__.py makes pytest
    # import the folder as a package
    work = Path(tempfile.mkdtemp(prefix="odeskin-mutation-blender-")) / "project"
    for part in COPY:
        src, dst = ROOT / part, work / part
        if src.is_dir():
            shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        elif src.exists():
            shutil.copy2(src, dst)
    return work


def judge(work: Path, judges: list[str], timeout: float | None):
    """Run the judges in `work`: (passed, seconds), passed None when timed out."""
    t0 = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *judges],
                           cwd=work, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return None, time.perf_counter() - t0
    return p.returncode == 0, time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--module", default="odeskin/drive.py")
    ap.add_argument("--judges", action="append", default=[])
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--limit", type=int, default=0, help="only the first N mutants (a trial run)")
    ap.add_argument("--resume", action="append", default=[],
                    help="a progress log (stderr) of an earlier run of the same code: its verdicts are kept")
    a = ap.parse_args(argv)
    judges = a.judges or ["tests/blender/test_character.py"]
    original = (ROOT / a.module).read_text()
    todo = list(mutants(a.module))
    if a.limit:
        todo = todo[:a.limit]
    works = [scratch() for _ in range(max(a.workers, 1))]
    ok, base = judge(works[0], judges, None)
    if not ok:
        raise SystemExit(f"the judges fail on the unmutated code: {' '.join(judges)}")
    print(f"{len(todo)} mutants of {a.module}; the judges take {base:.0f} s", file=sys.stderr, flush=True)
    free = list(works)
    status = {}
    for log in a.resume:
        for line in Path(log).read_text().splitlines():
            parts = line.split()
            if len(parts) == 3 and parts[2] in ("killed", "survived", "timeout") and parts[1].endswith(":"):
                status[parts[1][:-1]] = parts[2]
    done = set(status)

    def one(item):
        name, src = item
        work = free.pop()
        try:
            (work / a.module).write_text(src)
            passed, _ = judge(work, judges, 3 * base + 30)
        finally:
            (work / a.module).write_text(original)
            free.append(work)
        status[name] = "timeout" if passed is None else ("survived" if passed else "killed")
        print(f"  {len(status)}/{len(todo)} {name}: {status[name]}", file=sys.stderr, flush=True)

    with ThreadPoolExecutor(max_workers=len(works)) as pool:
        list(pool.map(one, [t for t in todo if t[0] not in done]))
    for w in works:
        shutil.rmtree(w.parent, ignore_errors=True)
    n = len(status)
    killed = sum(s == "killed" for s in status.values())
    timeout = sum(s == "timeout" for s in status.values())
    survived = n - killed - timeout
    print(f"### Mutation testing of {a.module} (mutmut's mutants, judged in real Blender by "
          f"{', '.join(judges)})\n")
    print("| mutants | killed | survived | timeout | score (killed or timed out / judged) |")
    print("| --- | --- | --- | --- | --- |")
    print(f"| {n} | {killed} | {survived} | {timeout} | {100.0 * (killed + timeout) / max(n, 1):.1f} % |")
    print(f"\n### Surviving mutants ({survived})\n")
    for name, src in todo:
        if status[name] != "survived":
            continue
        diff = [l.rstrip("\n") for l in difflib.unified_diff(original.splitlines(True), src.splitlines(True), n=0)
                if l.startswith(("+", "-")) and not l.startswith(("+++", "---"))]
        print(f"#### {name}\n\n```diff\n" + "\n".join(diff) + "\n```\n")


if __name__ == "__main__":
    main()
