"""The report's top box carries the calibration run's verdict: green pass, amber warn, red fail, grey unknown."""

from __future__ import annotations

import json
from pathlib import Path

from fls3d.report.html import ReportPage, render_report


def test_the_box_is_coloured_by_the_verdict_and_lists_the_reasons() -> None:
    failed = render_report(
        ReportPage(title="t", verdict=["theta: d_y +0.1 m"], status="fail", reasons=["re-extract with --fls-mirror"])
    )
    assert 'class="verdict verdict-fail"' in failed
    assert "verdict: FAIL" in failed
    assert "<li>re-extract with --fls-mirror</li>" in failed
    assert failed.index("verdict: FAIL") < failed.index("theta: d_y")
    passed = render_report(ReportPage(title="t", verdict=["theta"], status="pass"))
    assert 'class="verdict verdict-pass"' in passed
    unknown = render_report(ReportPage(title="t", verdict=["theta"]))
    assert "verdict-unknown" in unknown
    assert "no verdict" in unknown
    assert "verdict-pass" not in unknown.split("<style>")[1].split("</style>")[1]


def test_the_report_reads_the_verdict_through_the_run_folder(tmp_path: Path) -> None:
    from fls3d.cli.report import read_run_record

    verdict = {"status": "warn", "reasons": ["only 7 of 10 frames agree"], "figures": {}}
    (tmp_path / "calibration.json").write_text(json.dumps({"verdict": verdict}))
    record = read_run_record(tmp_path)
    assert record is not None
    assert record.verdict is not None
    assert record.verdict["status"] == "warn"
    (tmp_path / "calibration.json").write_text(json.dumps({"verdict": {"status": "great"}}))
    record = read_run_record(tmp_path)
    assert record is not None
    assert record.verdict is None, "an unknown status is no verdict"
