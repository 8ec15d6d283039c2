"""docs/fmu.md's closed-loop script runs as printed and holds v̄ near its set point."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def loop_script() -> str:
    text = (REPO / "docs" / "fmu.md").read_text(encoding="utf-8")
    section = text.split("## A closed loop", 1)[1]
    return re.search(r"```python\n(.*?)```", section, flags=re.S).group(1)  # type: ignore[union-attr]


def test_the_closed_loop_of_the_docs(base_fmu: Path, tmp_path: Path) -> None:
    script = tmp_path / "closed_loop.py"
    script.write_text(loop_script(), encoding="utf-8")
    png = tmp_path / "loop.png"
    done = subprocess.run([sys.executable, str(script), str(base_fmu), str(png)], capture_output=True, text=True,
                          cwd=tmp_path, timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    last, light, mean_error = (float(x) for x in re.findall(
        r"last v̄ ([\d.]+) L_i/τ at T0 = ([\d.]+) T_e; mean \|v̄ − set point\| over the last 200 τ: ([\d.e+-]+)",
        done.stdout)[0])
    assert abs(last - 2.5) < 0.02 and mean_error < 0.02  # held, where the open loop rolls at 2.08
    assert 1.0 < light < 1.5
    assert png.stat().st_size > 10_000
    assert "last v̄ 2.4952 L_i/τ at T0 = 1.2638 T_e" in (REPO / "docs" / "fmu.md").read_text(encoding="utf-8")
    assert f"last v̄ {last:.4f} L_i/τ at T0 = {light:.4f} T_e" in done.stdout
