"""The README's examples run, and its quick start names commands and files that exist."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_python_example_runs_and_adapts_the_payload_mass():
    blocks = re.findall(r"```python\n(.*?)```", README, re.S)
    assert blocks, "README has no Python example"
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)
    result = namespace["result"]
    assert result.completed
    # Panda hand link: 1.49552 kg nominal + 2 kg box.
    assert abs(result.final_estimates()["panda_link7.m"] - 3.49552) < 0.1
    assert result.metrics().rmse_last < 0.01


def test_quick_start_is_two_commands_on_existing_files():
    section = README.split("## Quick start", 1)[1].split("##", 1)[0]
    commands = re.findall(r"```bash\n(.*?)```", section, re.S)[0].strip().splitlines()
    assert len(commands) == 2
    scenario = re.search(r"adaptrack run (\S+)", commands[0]).group(1)
    assert (ROOT / scenario).is_file()
    assert "pytest" in commands[1]
    ci = (ROOT / ".ci" / "run").read_text()
    assert "python3 -m pytest -q" in ci and "python3 -m pytest -q" in commands[1]


def test_every_cli_command_in_the_readme_exists():
    out = subprocess.run([sys.executable, "-m", "adaptrack", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    for command in set(re.findall(r"`adaptrack (\w+)", README)):
        assert command in out.stdout, command


def test_benchmark_table_is_the_committed_results():
    """The README's speed table is generated from benchmarks/results.json, not typed in."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import json

        import bench
    finally:
        sys.path.pop(0)
    table = bench.markdown(json.loads((ROOT / "benchmarks" / "results.json").read_text()))
    assert table and table in README
