"""``fls3d report``: the page is written, every picture it references exists, and it says what it shows."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest

from fls3d import __version__
from fls3d.cli.app import main
from fls3d.evaluate import Table
from fls3d.report.html import Figure, ReportPage, Section, image_sources, render_report


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("report")
    assert main(["simulate", str(root / "sim"), "--frames", "4", "--seed", "8", "--world", "clean"]) == 0
    calibration = root / "sim" / "truth" / "calibration.toml"
    args = ["report", str(root / "sim"), "-c", str(calibration), "--out", str(root / "out"), "--overlays", "3"]
    assert main([*args, "--profile-frames", "2", "--profile-px", "10"]) == 0
    return root / "out"


def test_every_picture_the_page_references_exists_and_is_a_png(report_dir: Path) -> None:
    page = (report_dir / "report.html").read_text(encoding="utf-8")
    sources = image_sources(page)
    assert len(sources) >= 3 + 2  # the contact sheet, the profiles, the denoising views
    for source in sources:
        path = report_dir / source
        assert path.is_file(), source
        image = cv2.imread(str(path))
        assert image is not None
        assert min(image.shape[:2]) > 50


def test_the_page_holds_the_tables_profiles_settings_and_version(report_dir: Path) -> None:
    page = (report_dir / "report.html").read_text(encoding="utf-8")
    for text in ("Table I", "Table II", "Contact sheet", "Loss profiles", "tolerated start error", "Denoising example"):
        assert text in page
    assert f"fls3d {__version__}" in page
    assert "<td>truth</td>" in page  # simulated data: the truth as a second row
    assert "<script" not in page
    assert "http" not in page  # self-contained: nothing fetched from elsewhere


def test_render_report_escapes_text_and_lists_its_pictures() -> None:
    table = Table(title="T <1>", headers=("a", "b"), rows=(("x & y", "1"),), best=((False, True),))
    page = ReportPage(
        title="R & D",
        sections=[Section(title="S", tables=[table], figures=[Figure(src="a b/c&d.png", caption="<c>")], notes=["n"])],
    )
    text = render_report(page)
    assert "R &amp; D" in text
    assert "x &amp; y" in text
    assert '<td class="best">1</td>' in text
    assert image_sources(text) == ["a b/c&d.png"]
