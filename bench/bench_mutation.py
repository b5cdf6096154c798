"""Mutation testing of odeskin/core with mutmut: how many deliberate bugs the core tests catch.

    python bench/bench_mutation.py [--max-children 2] [--only odeskin/core/slicing.py] [--sample N]

Runs mutmut (a bench-only dependency) in a scratch copy of the project, so the checkout is
left alone, with the core tests (tests/core, no Blender) as the judges. Prints the score and
every surviving mutant's diff; `./run bench mutation` saves it as bench/results/mutation.md.
Slow (tens of minutes): not part of CI.  With `--sample N`, a seeded random sample of N of the
mutants is judged, drawn in proportion from each function (a module whose every mutant runs
through most of the suite, as the Elbow's solve does, takes hours whole); the score is then an
estimate, printed with its 95 % interval.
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
    ap.add_argument("--sample", type=int, default=0,
                    help="judge only a random sample of this many mutants, drawn per function in proportion")
    ap.add_argument("--seed", type=int, default=0, help="the sample's seed")
    ap.add_argument("--again", default="",
                    help="judge again only the mutants a saved result lists as survivors (its "
                         "'#### name' lines), e.g. after adding tests; the source must be unchanged since")
    a = ap.parse_args(argv)
    mutmut = shutil.which("mutmut", path=str(Path(sys.executable).parent)) or shutil.which("mutmut")
    if mutmut is None:
        raise SystemExit("mutmut is not installed: python -m pip install mutmut")
    work = Path(tempfile.mkdtemp(prefix="odeskin-mutation-"))
    for part in ("odeskin", "tests/conftest.py", "tests/core", "tests/kit", "bench/fem.py", "bench/fem_dolfinx.py", "sample_blends/makehuman", "pytest.ini"):
        src = ROOT / part
        dst = work / part
        if src.is_dir():
            shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)
    cfg = SETUP_CFG + ("only_mutate =\n" + "".join(f"    {p}\n" for p in a.only) if a.only else "")
    (work / "setup.cfg").write_text(cfg)
    names = []
    if a.again:
        names = sorted(set(re.findall(r"^#### ([\w.ǁ]+__mutmut_\d+)$", Path(a.again).read_text(), re.M)))
        if a.only:
            names = [n for n in names if any(_module(p) in n for p in a.only)]
        if not names:
            raise SystemExit(f"no surviving mutants named in {a.again}")
    elif a.sample > 0:
        # generate the mutants and the tests' coverage (a run that matches no mutant stops
        # there), list them, and judge a sample of them
        run([mutmut, "run", "--max-children", str(a.max_children), "no-such-mutant"], work)
        every = sorted(_statuses(mutmut, work))
        names = _sample(every, a.sample, a.seed)
    p = run([mutmut, "run", "--max-children", str(a.max_children)] + names, work)
    if p.returncode != 0:
        print(p.stdout[-3000:], p.stderr[-3000:])
        raise SystemExit("mutmut run failed")
    status = _statuses(mutmut, work)
    if names:
        sampled = set(names)
        status = {k: v for k, v in status.items() if k in sampled}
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
    if names and a.again:
        print(f"\nThe {len(names)} survivors named in {Path(a.again).name}, judged again.")
    elif names:
        lo, hi = _wilson(killed + counts.get("timeout", 0), judged)
        print(f"\nA seeded sample (seed {a.seed}) of {len(names)} of the {len(every)} mutants, drawn per function "
              f"in proportion: the whole module's score lies in {100 * lo:.1f}-{100 * hi:.1f} % (95 %, Wilson).")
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


def _module(path):
    """odeskin/core/elbow/order.py -> odeskin.core.elbow.order"""
    return path.removesuffix(".py").replace("/", ".")


def _statuses(mutmut, work):
    """Every mutant's name and mutmut's verdict on it ('killed', 'survived', 'not checked'...)."""
    status = {}
    for line in run([mutmut, "results", "--all", "true"], work).stdout.splitlines():
        m = re.match(r"\s*([\w.]+__mutmut_\d+): (.+)$", line)
        if m:
            status[m.group(1)] = m.group(2).strip()
    return status


def _sample(names, n, seed):
    """n of the mutant names, drawn without replacement from each function in proportion to its
    mutants (at least one from each), seeded."""
    import random
    rng = random.Random(seed)
    by_fn = {}
    for name in names:
        by_fn.setdefault(name.rsplit("__mutmut_", 1)[0], []).append(name)
    out = []
    for fn in sorted(by_fn):
        group = by_fn[fn]
        k = min(len(group), max(1, round(n * len(group) / len(names))))
        out += rng.sample(group, k)
    return sorted(out)


def _wilson(k, n, z=1.96):
    """The Wilson score interval of a proportion k / n."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * ((p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5) / (1 + z * z / n)
    return max(0.0, c - h), min(1.0, c + h)


if __name__ == "__main__":
    main()
