"""Regenerate docs/images/: every figure of two scenarios and screenshots of their report pages.

    PYTHONPATH=src python3 docs/make_images.py [--out docs/images]

Runs ``adaptrack run`` on ``panda_payload_swap`` and ``two_link`` (their own durations), copies
their PNG figures (palette-quantized, to keep the repository small) and opens each
``report.html`` in headless Chromium (network blocked) for two screenshots: the top of the page
(scenario and metrics) and the charts beside the 3-D view at t = 15 s.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("panda_payload_swap", "two_link")
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader"]


def _quantized(src: Path, dst: Path) -> None:
    from PIL import Image

    Image.open(src).convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(dst, optimize=True)


def _screenshots(report: Path, out: Path, stem: str, t: float) -> None:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        page = browser.new_page(viewport={"width": 1500, "height": 1000})
        page.route("**/*", lambda r: r.continue_() if r.request.url.startswith("file:") else r.abort())
        page.goto(report.as_uri())
        page.wait_for_function("window.report && (window.report.ready || window.report.error)", timeout=180_000)
        page.evaluate("(t) => window.report.setTime(t)", t)
        page.wait_for_timeout(500)
        with tempfile.TemporaryDirectory() as tmp:
            top = Path(tmp) / "top.png"
            page.screenshot(path=str(top))
            _quantized(top, out / f"{stem}_report_top.png")
            page.evaluate("() => document.getElementById('layout').scrollIntoView()")
            page.evaluate("() => window.scrollBy(0, -90)")
            page.wait_for_timeout(500)
            charts = Path(tmp) / "charts.png"
            page.screenshot(path=str(charts))
            _quantized(charts, out / f"{stem}_report.png")
        browser.close()


def main() -> int:
    """Regenerate the images of docs/images (the exit code: 0 when all were written)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "images")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name in SCENARIOS:
            run_dir = Path(tmp) / name
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "adaptrack",
                    "run",
                    str(ROOT / "scenarios" / f"{name}.yaml"),
                    "--out",
                    str(run_dir),
                    "--quiet",
                    "--plots",
                ],
                check=True,
                stdout=subprocess.DEVNULL,
            )
            for png in sorted(run_dir.glob("*.png")):
                _quantized(png, args.out / f"{name}_{png.name}")
            _screenshots(run_dir / "report.html", args.out, name, 15.0)
            print(
                f"{name}: {len(list(run_dir.glob('*.png')))} figures, report "
                f"{(run_dir / 'report.html').stat().st_size / 1e6:.2f} MB"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
