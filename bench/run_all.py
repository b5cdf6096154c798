"""Run every benchmark and save their tables under bench/results/ (bench/results/blender-4.5/
with ODESKIN_BLENDER=4.5).

    python bench/run_all.py [accuracy|core|speed|quality|scale|character|stiffness|compiled|inputs|defaults|reach|mutation|physics ...]

Without names, all but mutation and physics (which take some minutes) run.
"""
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ALL = {"accuracy": "bench_accuracy.py", "core": "bench_core.py", "speed": "bench_speed.py", "quality": "bench_quality.py",
       "scale": "bench_scale.py", "mutation": "bench_mutation.py", "physics": "bench_physics.py",
       "character": "bench_character.py", "stiffness": "bench_stiffness.py",
       "compiled": "bench_compiled.py", "inputs": "bench_inputs.py", "defaults": "bench_defaults.py",
       "reach": "bench_reach.py"}
# mutation and physics (the FEM reference, cached in results/fem/ for quality) take long: ask
DEFAULT = ("accuracy", "core", "speed", "quality", "scale", "character", "stiffness", "compiled", "inputs", "defaults",
           "reach")


def main(argv):
    names = argv or list(DEFAULT)
    blender = os.environ.get("ODESKIN_BLENDER", "5.3")  # set by ./run
    out = HERE / "results" if blender == "5.3" else HERE / "results" / f"blender-{blender}"
    out.mkdir(exist_ok=True)
    for n in names:
        print(f"== {n} ==", flush=True)
        extra = ["--out", str(out)] if n == "quality" else []  # its plots go beside its tables
        p = subprocess.run([sys.executable, str(HERE / ALL[n]), *extra], capture_output=True, text=True)
        if p.returncode != 0:
            print(p.stdout[-2000:], p.stderr[-4000:])
            raise SystemExit(f"benchmark {n} failed")
        lines = [l for l in p.stdout.splitlines()
                 if l.startswith(("|", "#", "wrote", "  measured")) or not l.strip()]
        text = "\n".join(l for l in lines if not l.startswith("  measured")).strip() + "\n"
        if n == "mutation":  # its report holds the surviving mutants' diffs
            text = p.stdout.strip() + "\n"
        (out / f"{n}.md").write_text(text)
        print(text, flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
