"""Run every benchmark and save their tables under bench/results/.

    python bench/run_all.py [core|speed|quality ...]
"""
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ALL = {"accuracy": "bench_accuracy.py", "core": "bench_core.py", "speed": "bench_speed.py", "quality": "bench_quality.py",
       "scale": "bench_scale.py"}


def main(argv):
    names = argv or list(ALL)
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    for n in names:
        print(f"== {n} ==", flush=True)
        p = subprocess.run([sys.executable, str(HERE / ALL[n])], capture_output=True, text=True)
        if p.returncode != 0:
            print(p.stdout[-2000:], p.stderr[-4000:])
            raise SystemExit(f"benchmark {n} failed")
        lines = [l for l in p.stdout.splitlines()
                 if l.startswith(("|", "#", "wrote", "  measured")) or not l.strip()]
        text = "\n".join(l for l in lines if not l.startswith("  measured")).strip() + "\n"
        (out / f"{n}.md").write_text(text)
        print(text, flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
