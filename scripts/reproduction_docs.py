"""Regenerate docs/reproduction.md from one ``lce-car reproduce --out DIR`` run.

``docs/reproduction_preamble.md`` (commands, definitions) + the before/after table of critical
values (before: the numbers of the last report made with window averages, kept here as the
record they are; after: from DIR/results.json) + DIR/report.md, with its figures copied into
``docs/reproduction/``.

Usage: .venv/bin/python scripts/reproduction_docs.py DIR
"""

from __future__ import annotations

import json
import math
import re
import shutil
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
DOCS = REPO / "docs"
FIGURES = DOCS / "reproduction"
PI = math.pi

# The previous report (docs/reproduction.md before the attractor work): bisection on
# t_end = 600 runs at dt = 2e-3, v̄ over the second half. A record, not a result.
BEFORE = {
    "gravity": ("none in [0.05, 12]", "0.1370"),
    "limit_temperature": ("0.4372", "0.6215"),
    "thermal_contraction": ("0.1312", "0.1864"),
    "wheel_radius": ("none in [1, 4]", "none in [1, 4]"),
    "damping": ("0.1898", "0.1119"),
    "rolling_resistance": ("0.02365", "0.01654"),
    "lce_stiffness": ("2.796", "4.512"),
    "spring_stiffness": ("35.75", "22.18"),
    "illumination_angle": ("0.169π, 1.830π", "0.285π, 1.713π"),
}


def _v(name: str, v: float) -> str:
    return f"{v / PI:.4g}π" if name == "illumination_angle" else f"{v:.5g}"


def _pm(name: str, t: dict) -> str:
    """A bisected value with its ± (half its final bracket: 1e-3 of the range, coarser than the
    continuation's 1e-7 relative)."""
    half = 0.5 * abs(t["above"] - t["below"])
    if name == "illumination_angle":
        return f"{t['value'] / PI:.4g}π ± {half / PI:.1e}π"
    return f"{t['value']:.5g} ± {half:.1e}"


def before_after(results: dict) -> str:
    rows = []
    bis = {(r["name"], r["initial"]): r for r in results["bisection"]}
    for name, (paper_ic, rest) in BEFORE.items():
        cont = results["continuation"][name]
        kinds = []
        for br in cont["branches"]:
            c = br["critical"]
            if c is not None:
                kinds.append(f"{_v(name, c['value'])} ({c['kind']})")
        after = ", ".join(kinds) or "none in range"
        cells = [", ".join(_pm(name, t) for t in bis[(name, ic)]["critical"]) or "none"
                 for ic in ("paper", "rest")]
        claimed = ", ".join(_v(name, v) for v in bis[(name, "paper")]["claimed"])
        rows.append(f"| {name} | {paper_ic} | {rest} | {after} | {cells[0]} | {cells[1]} | {claimed} |")
    return "\n".join(rows)


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: reproduction_docs.py REPORT_DIR", file=sys.stderr)
        return 2
    src = Path(argv[0])
    report = (src / "report.md").read_text(encoding="utf-8")
    results = json.loads((src / "results.json").read_text(encoding="utf-8"))
    if FIGURES.exists():
        shutil.rmtree(FIGURES)
    FIGURES.mkdir(parents=True)
    for png in sorted([*src.glob("*.png"), *src.glob("*.gif")]):
        shutil.copy2(png, FIGURES / png.name)
    body = report.split("\n", 1)[1]  # drop the report's title
    body = re.sub(r"\]\(([\w.-]+\.(?:png|gif))\)", r"](reproduction/\1)", body)  # the GIFs too
    body = re.sub(r"^## ", "### ", body, flags=re.MULTILINE)
    preamble = (DOCS / "reproduction_preamble.md").read_text(encoding="utf-8")
    text = (preamble + before_after(results) + "\n\n## The report of one converged run\n\n"
            f"Made by `lce-car reproduce` ({results['wall_s']:.0f} s wall for this run).\n" + body)
    (DOCS / "reproduction.md").write_text(text, encoding="utf-8")
    print(f"wrote {DOCS / 'reproduction.md'} and {len(list(FIGURES.iterdir()))} files")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
