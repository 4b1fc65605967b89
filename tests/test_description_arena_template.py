"""`oal arena show`: post centres against the arena generator; the 1:1 template read back with xml.etree.

The SVG is parsed here independently of its writer: its physical size (width in mm over the
viewBox), its own scale bar, its origin mark and its post circles give world coordinates that
must equal the generator's layout (oal_description.arena.load_arena).
"""

from __future__ import annotations

import json
import math
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from oal_bringup.cli import main as oal_main
from oal_description.arena import load_arena
from oal_description.robot import load_robot

NS = {"svg": "http://www.w3.org/2000/svg"}


def _mm_per_unit(root: ET.Element) -> tuple[float, float]:
    w = re.fullmatch(r"([0-9.]+)mm", root.attrib["width"])
    h = re.fullmatch(r"([0-9.]+)mm", root.attrib["height"])
    assert w and h, "the template's size must be given in mm"
    _, _, vw, vh = (float(v) for v in root.attrib["viewBox"].split())
    return float(w.group(1)) / vw, float(h.group(1)) / vh


def _by_id(root: ET.Element, ident: str) -> ET.Element:
    el = root.find(f".//*[@id='{ident}']")
    assert el is not None, f"no element {ident!r} in the template"
    return el


def _read_template(path):
    """World coordinates (m) of every post circle, the radius and the start centre, from the SVG alone."""
    root = ET.parse(path).getroot()
    kx, ky = _mm_per_unit(root)
    bar = _by_id(root, "scale-bar-line")
    bar_mm = math.hypot((float(bar.attrib["x2"]) - float(bar.attrib["x1"])) * kx,
                        (float(bar.attrib["y2"]) - float(bar.attrib["y1"])) * ky)
    labelled_m = float(_by_id(root, "scale-bar").attrib["data-length-m"])
    label = " ".join(t.text or "" for t in _by_id(root, "scale-bar").iter(f"{{{NS['svg']}}}text"))
    origin = _by_id(root, "origin-mark")
    ox, oy = float(origin.attrib["cx"]), float(origin.attrib["cy"])

    def world(cx: float, cy: float) -> tuple[float, float]:  # paper y grows down, world y up
        return (cx - ox) * kx / 1000.0, -(cy - oy) * ky / 1000.0

    circles = root.findall(".//svg:g[@id='posts']//svg:circle", NS)
    posts = np.array([world(float(c.attrib["cx"]), float(c.attrib["cy"])) for c in circles]).reshape(-1, 2)
    radii = {float(c.attrib["r"]) * kx / 1000.0 for c in circles}
    start = _by_id(root, "start-centre")
    return {"bar_mm": bar_mm, "bar_labelled_m": labelled_m, "bar_label": label, "posts": posts,
            "radii": radii, "start": world(float(start.attrib["cx"]), float(start.attrib["cy"])),
            "kx": kx, "ky": ky}


@pytest.mark.parametrize(("name", "seed"),
                         [("sparse_posts", None), ("sparse_posts", 7), ("single_post", None)])
def test_svg_template_matches_the_generator_at_its_own_scale(tmp_path, name, seed):
    svg = tmp_path / "t.svg"
    argv = ["arena", "show", name, "--svg", str(svg), "--json"]
    argv += [] if seed is None else ["--seed", str(seed)]
    assert oal_main(argv) == 0
    arena = load_arena(name, robot=load_robot(), seed=seed)
    t = _read_template(svg)
    # 1:1: one user unit is one millimetre both ways, and the scale bar is as long as it says
    assert t["kx"] == pytest.approx(1.0) and t["ky"] == pytest.approx(1.0)
    assert t["bar_mm"] == pytest.approx(1000.0 * t["bar_labelled_m"], abs=1e-6)
    assert f"{1000 * t['bar_labelled_m']:.0f} mm" in t["bar_label"]
    assert t["posts"].shape == arena.posts.shape and arena.n_posts > 0
    np.testing.assert_allclose(t["posts"], arena.posts, atol=1e-6)  # SVG numbers carry 1 um
    assert len(t["radii"]) == 1 and t["radii"].pop() == pytest.approx(arena.post_radius_m, abs=1e-6)
    np.testing.assert_allclose(t["start"], arena.start_pose[:2], atol=1e-6)


def test_json_lists_posts_in_metres_with_motive_axes(capsys):
    assert oal_main(["arena", "show", "sparse_posts", "--seed", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    arena = load_arena("sparse_posts", robot=load_robot(), seed=3)
    np.testing.assert_allclose([[p["x"], p["y"]] for p in out["posts"]], arena.posts)
    assert out["post_radius_m"] == pytest.approx(arena.post_radius_m)
    assert out["start"]["x"] == 0.0 and out["start"]["heading"] == 0.0
    # Motive y up: Motive x = world x, Motive z = -world y, height 0 on the floor
    for p in out["posts"]:
        assert p["motive"] == pytest.approx([p["x"], 0.0, -p["y"]])
    assert out["seed"] == 3


def test_text_output_and_bad_name(capsys):
    assert oal_main(["arena", "show", "single_post"]) == 0
    text = capsys.readouterr().out
    assert "start pose: centre (0.000, 0.000) m, heading 0.0 deg" in text
    x, y = load_arena("single_post").posts[0]
    assert f"{x:8.3f}  {y:8.3f}" in text
    assert oal_main(["arena", "show", "dense_post"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no arena 'dense_post'" in err[0]


def test_pdf_page_is_the_sheet_at_one_to_one(tmp_path):
    from oal_description.arena_template import sheet_for

    pdf = tmp_path / "t.pdf"
    assert oal_main(["arena", "show", "single_post", "--pdf", str(pdf)]) == 0
    data = pdf.read_bytes()
    assert data.startswith(b"%PDF")
    box = re.search(rb"/MediaBox\s*\[\s*0\s+0\s+([0-9.]+)\s+([0-9.]+)\s*\]", data)
    assert box, "no MediaBox in the PDF"
    robot = load_robot()
    sheet = sheet_for(load_arena("single_post", robot=robot), robot.body_length_m)
    pt_per_mm = 72.0 / 25.4
    assert float(box.group(1)) == pytest.approx(sheet.width_mm * pt_per_mm, abs=0.5)
    assert float(box.group(2)) == pytest.approx(sheet.height_mm * pt_per_mm, abs=0.5)
