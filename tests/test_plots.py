"""missiond plot: the studio missions' pictures are generated and are real images."""

from __future__ import annotations

import importlib.util
import io
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from PIL import Image

from missiond.cli import main
from missiond.ui.plots import default_chain_indices, parse_run_log
from planners.errors import InputError
from planners.plan import Plan

REPO = Path(__file__).resolve().parent.parent
MISSION = REPO / "configs" / "studio-two-contacts.yaml"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def load_make_images() -> ModuleType:
    spec = importlib.util.spec_from_file_location("make_images", REPO / "docs" / "make_images.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def images(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    out = tmp_path_factory.mktemp("img")
    return list(load_make_images().make_images(out))


def assert_real_png(path: Path, *, min_colours: int = 50) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, f"{path} is not a PNG"
    assert len(data) > 30_000, f"{path} is only {len(data)} bytes"
    with Image.open(io.BytesIO(data)) as im:
        im.load()
        w, h = im.size
        assert w >= 900 and h >= 500, f"{path}: {w} x {h} px"
        px = np.asarray(im.convert("RGB"))
    packed = (px[..., 0].astype(np.uint32) << 16) | (px[..., 1].astype(np.uint32) << 8) | px[..., 2]
    colours = len(np.unique(packed))
    assert colours >= min_colours, f"{path}: {colours} distinct colours, looks blank"
    # not mostly one colour: the figure has content beyond the white background
    white = np.all(px > 245, axis=2).mean()
    assert white < 0.95, f"{path}: {white:.0%} white"


def test_the_studio_missions_pictures_are_generated(images: list[Path]) -> None:
    names = sorted(p.name for p in images)
    assert names == sorted(
        [f"{kind}-studio-{m}.png" for kind in ("plan", "run", "lab")
         for m in ("raycast", "relaxation", "two-contacts")]
        + ["reach-studio.png", "dashboard.svg", "ground-robot.png"]
    )
    for p in images:
        if p.suffix == ".png":
            assert_real_png(p)


def test_the_dashboard_picture_is_a_frame_of_the_renderer(images: list[Path]) -> None:
    svg = next(p for p in images if p.name == "dashboard.svg").read_text()
    assert svg.lstrip().startswith("<svg")
    for text in ("EXECUTING", "waypoint&#160;46&#160;/&#160;77", "depth&#160;1"):
        assert text in svg, text


def test_committed_docs_images_match_the_generated_set(images: list[Path]) -> None:
    img = REPO / "docs" / "img"
    committed = sorted(p.name for p in img.iterdir() if p.suffix in (".png", ".svg"))
    assert committed == sorted(p.name for p in images), "run: python docs/make_images.py"
    for name in committed:
        if name.endswith(".png"):
            assert_real_png(img / name)


def test_plot_writes_svg_by_suffix(tmp_path: Path) -> None:
    out = tmp_path / "reach.svg"
    assert main(["plot", "reach", str(MISSION), "--heights", "1.0", "-o", str(out)]) == 0
    text = out.read_text()
    assert text.lstrip().startswith("<?xml") and "<svg" in text
    assert len(text) > 10_000


def test_plot_plan_from_csv_uses_the_json_beside_it(tmp_path: Path) -> None:
    csv = tmp_path / "p.csv"
    assert main(["plan", str(MISSION), "-o", str(csv)]) == 0
    assert (tmp_path / "p.json").exists()
    out = tmp_path / "plan.png"
    assert main(["plot", "plan", str(csv), "--mission", str(MISSION), "--at", "0,10,40",
                 "-o", str(out)]) == 0
    assert_real_png(out)


def test_bad_inputs_fail_with_one_line_naming_the_problem(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["plot", "reach", str(MISSION), "-o", str(tmp_path / "x.jpg")]) == 2
    assert "unknown image type '.jpg'; expected one of .png, .svg, .pdf" in capsys.readouterr().err
    assert main(["plot", "reach", str(MISSION), "--heights", "9", "-o",
                 str(tmp_path / "x.png")]) == 2
    assert "--heights: 9 m is outside the map's z range" in capsys.readouterr().err
    csv = tmp_path / "p.csv"
    assert main(["plan", str(MISSION), "-o", str(csv)]) == 0
    capsys.readouterr()
    assert main(["plot", "plan", str(csv), "--mission", str(MISSION), "--at", "100000",
                 "-o", str(tmp_path / "x.png")]) == 2
    assert "--at: waypoint 100000 is outside the plan" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_run_log_errors_name_the_line_and_column() -> None:
    with pytest.raises(InputError, match="no 't_s' column"):
        parse_run_log("a,b\n1,2\n", source="r.csv")
    with pytest.raises(InputError, match=r"r.csv:3: true_y: not a number: 'x'"):
        parse_run_log("t_s,true_x,true_y,true_z\n0,1,2,3\n1,1,x,3\n", source="r.csv")
    with pytest.raises(InputError, match=r"r.csv:2: expected 4 columns, got 2"):
        parse_run_log("t_s,true_x,true_y,true_z\n0,1\n", source="r.csv")
    log = parse_run_log("t_s,est_x,est_y,est_z\n0,1,2,3\n1,1,2,4\n")
    pts = log.points("est")
    assert pts is not None and pts.shape == (2, 3) and log.points("true") is None


def test_default_chains_follow_the_contact_changes() -> None:
    reel = (0.0, 0.0, 0.0)
    cp = (1.0, 1.0, 1.0)
    stacks = tuple(((reel,) if k < 50 else (reel, cp)) for k in range(100))
    plan = Plan(waypoints_m=np.zeros((100, 3)), contact_stacks=stacks, goal_indices=(99,))
    picks = default_chain_indices(plan)
    assert 99 in picks
    assert any(50 <= i < 60 for i in picks)
    assert len(picks) <= 4 and picks == sorted(set(picks))


def test_plot_run_works_with_the_run_log_alone_or_with_its_mission(tmp_path: Path) -> None:
    run = tmp_path / "run.csv"
    assert main(["fly", str(MISSION), "--log", str(run)]) == 0
    alone = tmp_path / "alone.png"
    assert main(["plot", "run", str(run), "-o", str(alone)]) == 0
    assert_real_png(alone)
    replanned = tmp_path / "replanned.svg"
    assert main(["plot", "run", str(run), "--mission", str(MISSION), "-o", str(replanned)]) == 0
    assert "<svg" in replanned.read_text()
