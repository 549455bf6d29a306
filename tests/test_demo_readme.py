"""The newcomer's first screen: ``relnav demo`` run from a folder outside
the checkout (as a user who installed the package runs it, with no
``../shared/data`` around) prints exactly what the README shows."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from conftest import RELNAV_ROOT

README = Path(__file__).resolve().parents[1] / "README.md"


def _readme_demo_block() -> list[str]:
    text = README.read_text(encoding="utf-8")
    section = text[text.index("## What the demo prints") :]
    match = re.search(r"```\n(.*?)```", section, re.DOTALL)
    assert match, "README: no demo output block under 'What the demo prints'"
    return match.group(1).rstrip("\n").splitlines()


def test_demo_outside_the_checkout_prints_the_readme_figures(tmp_path: Path) -> None:
    env = {key: value for key, value in os.environ.items() if key != "RELNAV_DATA"}
    env["PYTHONPATH"] = os.pathsep.join([str(RELNAV_ROOT), *filter(None, [env.get("PYTHONPATH")])])
    result = subprocess.run(
        [sys.executable, "-m", "relnav", "demo"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    expected = _readme_demo_block()
    printed = result.stdout.splitlines()[: len(expected)]
    assert printed == expected, "\n".join(printed)
    assert "warning" not in result.stderr
    assert (tmp_path / "out" / "demo" / "figures" / "position.png").is_file()
