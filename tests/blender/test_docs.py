"""The user guide against the code: every setting and operator the add-on registers has its entry
in docs/settings.md (and nothing else does), every message it can give has an entry in
docs/troubleshooting.md, the README is short, links every page, and its script runs as written."""
import ast
import re

import bpy

from conftest import ROOT

DOCS = ROOT / "docs"
GUIDE = ("character.md", "rings.md", "force-models.md", "settings.md", "performance.md",
         "farm-and-export.md", "troubleshooting.md", "benchmarks.md")


def _sections(text):
    """{heading: body} for the page's ## and ### headings."""
    out, head = {}, None
    for line in text.splitlines():
        if line.startswith("## ") or line.startswith("### "):
            head = line.lstrip("#").strip()
            out[head] = ""
        elif head is not None:
            out[head] += line + "\n"
    return out


def _table_names(body):
    """The Python names in the second column of a section's tables."""
    return {m.group(1) for line in body.splitlines() if line.startswith("| ")
            for m in [re.match(r"\|[^|]*\| `([a-z_]+)` \|", line)] if m}


def _registered():
    pg = bpy.types.Object.bl_rna.properties["odeskin"].fixed_type
    skin = {p.identifier for p in pg.properties if p.identifier not in ("rna_type", "name") and not p.is_hidden}
    item = pg.properties["more_pose_shapes"].fixed_type
    pose = {p.identifier for p in item.properties if p.identifier not in ("rna_type", "name")}
    ops = {}
    for name in dir(bpy.types):
        if name.startswith("ODESKIN_OT_"):
            short = name[len("ODESKIN_OT_"):]
            rna = getattr(bpy.ops.odeskin, short).get_rna_type()
            ops[f"odeskin.{short}"] = {p.identifier for p in rna.properties if p.identifier != "rna_type"}
    return skin, pose, ops


def test_settings_page_has_every_setting_and_operator_and_nothing_else(addon):
    skin, pose, ops = _registered()
    assert len(skin) > 20 and "playback" in skin and "odeskin.compile" in ops
    sections = _sections((DOCS / "settings.md").read_text())
    assert _table_names(sections["Skin settings"]) == skin
    assert _table_names(sections["Each further pose shape (Several Poses)"]) == pose
    documented = {}
    for head, body in sections.items():
        m = re.search(r"\(`(odeskin\.[a-z_]+)`\)$", head)
        if m:
            documented[m.group(1)] = _table_names(body)
    assert set(documented) == set(ops)
    for op, props in ops.items():
        assert documented[op] == props, op


def _messages():
    """Every message the add-on's code can give the user: the constant text of each InputError,
    RigError and LayoutError it raises and each error it reports, placeholders as {}."""
    out = []
    for f in sorted((ROOT / "odeskin").rglob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            if not isinstance(node, ast.Call):
                continue
            fn = node.func
            name = fn.id if isinstance(fn, ast.Name) else getattr(fn, "attr", "")
            arg = None
            if name in ("InputError", "RigError", "LayoutError") and node.args:
                arg = node.args[0]
            elif name == "report" and len(node.args) >= 2 and "ERROR" in ast.unparse(node.args[0]):
                arg = node.args[1]
            if arg is not None:
                out.append((f"{f.name}:{node.lineno}", _text(arg)))
    return out


def _text(a):
    if isinstance(a, ast.Constant) and isinstance(a.value, str):
        return a.value
    if isinstance(a, ast.JoinedStr):
        return "".join(v.value if isinstance(v, ast.Constant) else "{}" for v in a.values)
    if isinstance(a, ast.BinOp):
        return _text(a.left) + _text(a.right)
    return "{}"


def test_every_message_the_addon_gives_has_a_troubleshooting_entry():
    page = (DOCS / "troubleshooting.md").read_text()
    phrases = [p for line in page.splitlines() if line.startswith("### ") for p in re.findall(r"`([^`]+)`", line)]
    assert len(phrases) > 40
    messages = _messages()
    assert len(messages) > 80
    missing = []
    for where, msg in messages:
        msg = msg.removeprefix("odeskin: ")
        if msg.startswith("{}"):  # passes another message on (it is checked where it is made)
            continue
        if not any(p in msg for p in phrases):
            missing.append((where, msg))
    assert not missing, missing


def test_readme_is_short_and_links_every_page_of_the_guide():
    readme = (ROOT / "README.md").read_text()
    assert len(readme) <= 8000, len(readme)
    order = ["# odeskin", "![", "## Two commands", "## Install in Blender", "## Skin a character's arm",
             "## What it costs and what it gains", "## The guide", "## Licence"]
    at = [readme.index(h) for h in order]
    assert at == sorted(at)
    for page in GUIDE + ("architecture.md",):
        assert f"(docs/{page})" in readme, page
        assert (DOCS / page).exists(), page
    for page in GUIDE:  # each page opens with what it is for
        first = (DOCS / page).read_text().split("\n\n")[1]
        assert first.startswith("This page is for"), page
    for link in re.findall(r"\]\(([^)#]+)\)", readme):
        if not link.startswith("http"):
            assert (ROOT / link).exists(), link
    # the table is the results file's, not typed
    assert "<!-- bench:summary -->\n| on the human sample" in readme
    assert "MakeHuman" in readme and "CC0" in readme and "GPL-3.0-or-later" in readme
    changelog = (ROOT / "CHANGELOG.md").read_text()
    version = re.search(r'^version = "([0-9.]+)"', (ROOT / "blender_manifest.toml").read_text(), re.M).group(1)
    assert f"## [{version}]" in changelog and version != "0.1.0" and "## [0.1.0]" in changelog


def test_guide_pages_link_to_pages_and_files_that_exist():
    for page in GUIDE + ("architecture.md",):
        text = (DOCS / page).read_text()
        for link in re.findall(r"\]\(([^)#]+)\)", text):
            if not link.startswith("http"):
                assert (DOCS / link).resolve().exists(), (page, link)


def test_readme_script_skins_the_human_right_arm_as_written(addon):
    readme = (ROOT / "README.md").read_text()
    part = readme[readme.index("## Skin a character's arm"):readme.index("## What it costs")]
    code = re.search(r"```python\n(.*?)```", part, re.S).group(1)
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / "human.blend"))
    before = {o.name for o in bpy.data.objects}
    exec(code, {"bpy": bpy})
    new = {o.name for o in bpy.data.objects} - before
    skin = bpy.data.objects[next(n for n in new if n.endswith(".skin"))]
    assert skin.odeskin.is_bound and skin.odeskin.playback == "COMPILED"
    assert skin.odeskin.bound_chain.split("\n")[0] == "upperarm01.R"
    body = bpy.data.objects["Human"]
    assert any(kb.name.startswith(f"ode:{skin.name}:") for kb in body.data.shape_keys.key_blocks)
    sd = body.modifiers[f"ODE Skin {skin.name}"]  # the character's Surface Deform for it: off while compiled
    assert sd.type == "SURFACE_DEFORM" and not sd.show_viewport and not sd.show_render
    skin.odeskin.playback = "LIVE"
    assert sd.show_viewport and sd.show_render
    assert all(kb.mute for kb in body.data.shape_keys.key_blocks if kb.name.startswith(f"ode:{skin.name}:"))
    skin.odeskin.playback = "COMPILED"
    assert not sd.show_viewport
    # the left arm's skin, shipped compiled, is still there and still compiled
    assert bpy.data.objects["Human.Arm.rings.skin"].odeskin.playback == "COMPILED"
