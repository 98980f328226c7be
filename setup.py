"""Build hook: the wheel carries the bundled ``robots/`` and ``scenarios/``.

They stay at the repository's top level (the product's layout), so ``build_py`` copies them
into ``adaptrack/_bundled/`` of the built package. An editable install needs no copy:
:mod:`adaptrack.bundled` finds them in the source tree. Everything else is in pyproject.toml.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
BUNDLED = ("robots", "scenarios")


class BuildWithBundledData(build_py):
    """``build_py`` that also copies the top-level data folders into the package."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        target = Path(self.build_lib) / "adaptrack" / "_bundled"
        for folder in BUNDLED:
            source = ROOT / folder
            if not source.is_dir():
                raise SystemExit(f"setup.py: {source} is missing; the wheel must carry it")
            shutil.rmtree(target / folder, ignore_errors=True)
            shutil.copytree(source, target / folder,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


setup(cmdclass={"build_py": BuildWithBundledData})
