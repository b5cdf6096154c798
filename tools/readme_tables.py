"""Copy the benchmark tables from bench/results/ into README.md (between markers).

    python tools/readme_tables.py
"""
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"


def section(text, start, end=None):
    s = text.index(start)
    e = text.index(end, s) if end else len(text)
    return text[s:e].strip()


def sample_physics(q):
    """The samples' distance-to-FEM tables, each under its joint's name."""
    out = []
    for part in q.split("### Joint quality, ")[2:]:
        title = part.split(" (", 1)[0]
        out.append(f"#### {title}: RMS surface distance to the FEM reference, mm\n\n"
                   + section(part, "| deformer", "#### Volume change"))
    return "\n\n".join(out)


def tables():
    q = (RESULTS / "quality.md").read_text()
    return {
        "joints": section(q, "#### RMS surface distance", "### Joint quality, fingers"),
        "sample_joints": sample_physics(q),
        "sculpted": section(q, "#### Largest deviation from the rest rings at rest and from the sculpted",
                            "### Held-out poses"),
        "held_out": section(q, "#### Interpolation: RMS", "wrote "),
        "speed": (RESULTS / "speed.md").read_text().strip().replace("### ", "#### "),
        "scale": section((RESULTS / "scale.md").read_text(), "| bind", "\n\n"),
        "accuracy": (RESULTS / "accuracy.md").read_text().strip(),
        "character": section((RESULTS / "character.md").read_text(), "#### Frame time"),
        "stiffness": section((RESULTS / "stiffness.md").read_text(), "| material", "\n\n"),
    }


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
