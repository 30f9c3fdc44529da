"""One home and one look for every picture: rdkit_dance.views and its theme.

The theme is the only source of colours, line widths, colour maps and figure sizes of the
picture modules (views/, animate/ with the player's JavaScript and CSS, and studio/ with
the beat timeline's): a
scan of their source finds no colour or size written anywhere else, and the pictures made
from it agree (the stick figure's left is the 3-D dancer's left).
"""
from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rdkit_dance.views import theme

PKG = Path(__file__).resolve().parents[1] / "rdkit_dance"
#: The picture modules, whose look must come from views/theme.py.
PICTURE_DIRS = ("views", "animate", "studio")

# Keyword arguments and parameters that take a colour, a colour map or a figure size.
_STYLE_ARGS = {"color", "colors", "c", "cmap", "mec", "mfc", "edgecolor", "edgecolors",
               "facecolor", "facecolors", "fc", "ec", "figsize", "fill", "stroke"}
_HEX = re.compile(r"#[0-9a-fA-F]{6}\b|#[0-9a-fA-F]{3}\b")
#: A colour in JavaScript or CSS: hex, or a colour function (rgb(), rgba(), hsl(), hsla()).
_WEB_COLOR = re.compile(_HEX.pattern + r"|\b(?:rgba?|hsla?)\([^)]*\)")


def _literal_style(node: ast.AST) -> bool:
    """A colour or size written as a literal: a string, or a tuple of numbers."""
    if isinstance(node, ast.Constant):
        return isinstance(node.value, str)
    return isinstance(node, ast.Tuple) and all(isinstance(e, ast.Constant) for e in node.elts)


def style_literals(path: Path) -> list[str]:
    """Where a file writes a colour, colour map or figure size itself, as ``file:line: what``."""
    text = path.read_text()
    if path.suffix in (".js", ".css"):
        return [f"{path.name}:{i}: {m.group(0)}" for i, line in enumerate(text.splitlines(), 1)
                for m in _WEB_COLOR.finditer(line)]
    out = []
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) \
                and re.fullmatch(_HEX.pattern, node.value):
            out.append(f"{path.name}:{node.lineno}: {node.value}")
        elif isinstance(node, ast.Call):
            out += [f"{path.name}:{node.lineno}: {kw.arg}={ast.unparse(kw.value)}"
                    for kw in node.keywords if kw.arg in _STYLE_ARGS and _literal_style(kw.value)]
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            args = node.args.args[len(node.args.args) - len(node.args.defaults):]
            out += [f"{path.name}:{node.lineno}: {a.arg}={ast.unparse(d)}"
                    for a, d in zip(args, node.args.defaults)
                    if a.arg in _STYLE_ARGS and _literal_style(d)]
    return out


def test_the_theme_is_the_only_source_of_colours_and_sizes():
    files = [p for d in PICTURE_DIRS if (PKG / d).is_dir() for p in sorted((PKG / d).rglob("*"))
             if p.suffix in (".py", ".js", ".css") and p.name != "theme.py"]
    assert len(files) > 10
    found = [hit for f in files for hit in style_literals(f)]
    assert found == []


def test_the_scan_finds_what_it_looks_for(tmp_path):
    # The checker itself can fail: each way of writing a colour or a size is reported.
    bad = tmp_path / "bad.py"
    bad.write_text('import x\nC = "#12ab34"\nx.plot(1, color="crimson")\n'
                   'x.subplots(figsize=(4, 3))\ndef f(a, color="k"):\n    pass\n'
                   'x.bar(1, colors=255)\n')
    assert sorted(h.split(": ", 1)[1] for h in style_literals(bad)) == [
        "#12ab34", "color='crimson'", "color='k'", "figsize=(4, 3)"]
    css = tmp_path / "bad.css"
    css.write_text(".a { color: #fff; background: var(--x); }\n")
    assert style_literals(css) == ["bad.css:1: #fff"]
    js = tmp_path / "bad.js"
    js.write_text('ctx.fillStyle = "rgba(0, 0, 0, 0.5)";\nctx.fillStyle = colors.wave;\n'
                  'el.style.color = "hsl(120, 50%, 50%)";\n')
    assert style_literals(js) == ["bad.js:1: rgba(0, 0, 0, 0.5)", "bad.js:3: hsl(120, 50%, 50%)"]


def test_stick_figures_and_the_3d_dancer_share_their_colours():
    # The matplotlib figure's left bones are the pyvista dancer's left (the lessons show both).
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    from rdkit_dance import animate, views
    from rdkit_dance.skeleton import JOINT_NAMES, PARENTS, rest_pose
    assert animate.COLORS == {**theme.BODY, **theme.SCENE}
    ax = views.plot_pose(rest_pose())
    bones = ax.collections[0].get_colors()       # one per bone, in child-joint order
    children = [k for k in range(len(PARENTS)) if PARENTS[k] >= 0]
    lknee = children.index(JOINT_NAMES.index("lknee"))
    rknee = children.index(JOINT_NAMES.index("rknee"))
    np.testing.assert_allclose(bones[lknee][:3], np.array(theme.BODY["left"]) / 255, atol=1e-6)
    np.testing.assert_allclose(bones[rknee][:3], np.array(theme.BODY["right"]) / 255, atol=1e-6)
    import matplotlib.pyplot as plt
    plt.close("all")


def test_genre_colours_are_tab10_in_sorted_order():
    matplotlib = pytest.importorskip("matplotlib")
    tab10 = matplotlib.colormaps["tab10"]
    genres = ["waltz", "house", "breaking", "popping"] + [f"g{i}" for i in range(9)]
    colours = theme.genre_colors(genres)
    for i, g in enumerate(sorted(genres)):
        assert colours[g] == tuple(tab10(i % 10))
    # Lesson 04's level colours are matplotlib's first two cycle colours, as they were.
    assert theme.LEVEL == {"top": matplotlib.colors.to_hex("C0"),
                           "bottom": matplotlib.colors.to_hex("C1")}


def test_the_player_gets_the_theme():
    # The timeline's colours travel to the browser with the widget (player.js sets them as
    # CSS variables; the scan above finds none written in player.js or player.css).
    pytest.importorskip("anywidget")
    from rdkit_dance import animate
    from rdkit_dance.skeleton import rest_pose
    if not animate.rendering_available():
        pytest.skip("no off-screen rendering here")
    player = animate.Player(np.repeat(rest_pose()[None], 4, axis=0), size=(96, 64),
                            backend="static")
    try:
        assert player.widget.colors == theme.PLAYER
    finally:
        player.close()
    assert theme.PLAYER["key"] == theme.INK["beat"]     # the figures' music-beat colour


def test_views_imports_each_room_when_a_name_is_used():
    code = ("import sys; import rdkit_dance.views as v; from rdkit_dance.views import theme; "
            "light = not any(m in sys.modules for m in ('matplotlib', 'networkx', 'torch')); "
            "from rdkit_dance.views import figures; ok = v.plot_pose is figures.plot_pose; "
            "print(light, ok, 'plot_pose' in dir(v))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.stdout.split() == ["True", "True", "True"], r.stderr
    from rdkit_dance import views
    with pytest.raises(AttributeError, match="no attribute 'plot_poses'"):
        views.plot_poses  # noqa: B018


def test_span_pictures_draw_the_mask_and_the_weighting():
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rdkit_dance.interpolator import end_weight, joint_attention_mask
    from rdkit_dance.views import plot_attention_mask, plot_end_weight
    ax = plot_attention_mask(n_style=1, n_top=2, n_b=5, attention="joint")
    np.testing.assert_array_equal(ax.images[0].get_array(), joint_attention_mask(1, 2, 5))
    assert "fig. 5" in ax.get_title()
    ax = plot_end_weight((0.0, 2.0))
    x, y = ax.get_lines()[1].get_data()
    np.testing.assert_allclose(y, end_weight(x, 2.0))
    assert ax.get_lines()[1].get_label() == "alpha = 2 (paper)"
    plt.close("all")
