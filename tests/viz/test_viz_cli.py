"""``adaptrack run --viz / --html`` through the real command line (server started, or not)."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

PROBE = """
import sys
from adaptrack.cli.main import main
rc = main(sys.argv[1:])
print("MODULES", "adaptrack.viz" in sys.modules, "meshcat" in sys.modules)
sys.exit(rc)
"""


def _run(*args, timeout=240):
    return subprocess.run(
        [sys.executable, "-c", PROBE, *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )


def test_viz_on_an_invalid_scenario_starts_no_server(tmp_path):
    bad = tmp_path / "bad.yaml"
    text = (ROOT / "scenarios" / "lesson.yaml").read_text().replace("dt: 1e-3", "dt: -1e-3")
    bad.write_text(text)
    out = tmp_path / "out"
    done = _run("run", str(bad), "--viz", "--no-browser", "--viz-timeout", "1", "--out", str(out))
    assert done.returncode == 2, done.stderr
    assert "simulation.dt" in done.stderr and "Traceback" not in done.stderr
    # The viewer code (and so meshcat's server) was never even imported.
    assert "MODULES False False" in done.stdout
    assert "meshcat viewer" not in done.stdout
    assert not out.exists() or not any(out.iterdir())


def test_viz_and_html_on_the_lesson(tmp_path):
    out = tmp_path / "out"
    html = tmp_path / "lesson.html"
    done = _run(
        "run",
        "scenarios/lesson.yaml",
        "--out",
        str(out),
        "--no-plots",
        "--viz",
        "--no-browser",
        "--speed",
        "40",
        "--viz-timeout",
        "1",
        "--html",
        str(html),
    )
    assert done.returncode == 0, done.stderr
    assert "http://127.0.0.1:" in done.stdout  # bound to loopback unless --viz-host says otherwise
    assert html.stat().st_size > 100_000
    page = html.read_text()
    assert "<script" in page and 'src="http' not in page  # self-contained: no external script
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True
