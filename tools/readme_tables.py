"""Copy the figures the README quotes from bench/results/ into it (between its markers), so no
number in it is typed by hand.

    python tools/readme_tables.py
"""
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"


def rows(md: str, header_start: str) -> list[list[str]]:
    """The rows of the first markdown table whose header starts with `header_start`."""
    lines = md.splitlines()
    i = next(k for k, l in enumerate(lines) if l.startswith("| " + header_start))
    out = []
    for line in lines[i + 2:]:
        if not line.startswith("|"):
            break
        out.append([c.strip() for c in line.strip().strip("|").split("|")])
    return out


def summary() -> str:
    """Three rows: the Armature modifier alone, odeskin compiled and odeskin live, on the human
    sample (bench/results/compiled.md)."""
    md = (RESULTS / "compiled.md").read_text()
    frame = {r[0]: r for r in rows(md, "deformer")}
    fit = next(r for r in rows(md, "rig") if r[0].startswith("human sample at its"))
    arm, comp = frame["Armature modifier alone"], frame["odeskin compiled (as shipped)"]
    live = frame["odeskin live (7 rigs solved a frame)"]
    head = ("| on the human sample | frame, ms (best) | x the Armature modifier | distance from the live "
            "skin over the skinned limbs, RMS / largest, mm |\n| --- | --- | --- | --- |")
    return "\n".join([
        head,
        f"| Armature modifier alone (linear blending, MakeHuman weights) | {arm[1]} | {arm[3]} | {fit[3]} / {fit[4]} |",
        f"| odeskin compiled (shape keys and drivers, as shipped) | {comp[1]} | {comp[3]} | {fit[1]} / {fit[2]} |",
        f"| odeskin live (7 rigs solved a frame: the reference) | {live[1]} | {live[3]} | 0 / 0 |",
    ])


JOINTS = [  # (the README's label, how its section in quality.md starts)
    ("bench limb (radius 150 mm)", "### Joint quality, two-bone limb"),
    ("finger's middle joint", "### Joint quality, fingers sample"),
    ("horse front leg's knee (carpus)", "### Joint quality, horse_front_leg sample"),
    ("horse rear leg's hock", "### Joint quality, horse_rear_leg sample"),
    ("MakeHuman elbow (its Rings from Mesh skin; the angle between its bones; the solid's reference "
     "reaches 90)", "### Joint quality, MakeHuman elbow"),
    ("MakeHuman knee (its Rings from Mesh skin; the angle between its bones)", "### Joint quality, MakeHuman knee"),
]


def joints() -> str:
    """The default's whole-surface RMS distance to the FEM reference on each joint, and the
    Elbow's with Thinning, beside the best of Blender's deformers at each angle
    (bench/results/quality.md)."""
    md = (RESULTS / "quality.md").read_text()
    out = ["| joint | odeskin's default (Elbow) | the Elbow with Thinning 0.45 | best of Armature LBS, DQS "
           "and Centers of Rotation |", "| --- | --- | --- | --- |"]
    for label, start in JOINTS:
        section = md[md.index(start):]
        section = section[section.index("#### RMS surface distance to the physical (FEM) reference, whole surface"):]
        table = rows(section, "deformer")
        mine = next(r for r in table if r[0] == "odeskin elbow (default)")[1:]
        thin = next(r for r in table if r[0] == "odeskin elbow, Thinning 0.45")[1:]
        others = [r[1:] for r in table if r[0].startswith(("Armature", "Centers of Rotation"))]
        best = [min(float(r[k]) for r in others) for k in range(len(mine))]
        out.append(f"| {label} | " + " / ".join(mine) + " | " + " / ".join(thin) + " | "
                   + " / ".join(f"{b:.2f}" for b in best) + " |")
    return "\n".join(out)


def tables():
    return {"summary": summary(), "joints": joints()}


def main():
    readme = ROOT / "README.md"
    text = readme.read_text()
    for name, body in tables().items():
        a, b = f"<!-- bench:{name} -->", f"<!-- /bench:{name} -->"
        s, e = text.index(a) + len(a), text.index(b)
        text = text[:s] + "\n" + body + "\n" + text[e:]
    readme.write_text(text)
    print("README tables updated")


if __name__ == "__main__":
    main()
