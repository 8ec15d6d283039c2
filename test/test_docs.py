"""scripts/check_docs.py: each kind of fault in small fake docs is found, with its file and line;
the same docs without the fault pass."""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

REPO = Path(__file__).resolve().parent.parent


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("check_docs", REPO / "scripts" / "check_docs.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["check_docs"] = module
    spec.loader.exec_module(module)
    return module


check_docs = _load()


def _help() -> object:
    """A small lce-car: `sim --bag --duration`, `bag repair DIR --out`."""
    parser = argparse.ArgumentParser(prog="lce-car")
    sub = parser.add_subparsers(dest="command")
    sim = sub.add_parser("sim")
    sim.add_argument("--bag")
    sim.add_argument("--duration")
    bag = sub.add_parser("bag").add_subparsers(dest="action")
    repair = bag.add_parser("repair")
    repair.add_argument("dir")
    repair.add_argument("--out")
    return check_docs.HelpIndex(parser)


GOOD_README = """\
# Demo

See [the twin](docs/twin.md), [its topics](docs/twin.md#topics-and-qos) and ![a picture](docs/img/car.png).
The layout is in `config/layout.json`; DDS hygiene is in docs/twin.md, "Topics and QoS".

```sh
lce-car sim --bag runs/base     # a run
lce-car bag repair runs/base --out runs/fixed
```
"""

GOOD_TWIN = """\
# The twin

## Topics and QoS

Back to [the top](#the-twin); see "Topics and QoS". `sim --duration` sets the length.

## Simulator control (simulation_interfaces)

<img src="img/car.png">
"""


def _tree(root: Path, readme: str = GOOD_README, twin: str = GOOD_TWIN) -> Path:
    (root / "docs" / "img").mkdir(parents=True)
    (root / "config").mkdir()
    (root / "config" / "layout.json").write_text("{}")
    (root / "docs" / "img" / "car.png").write_bytes(b"png")
    (root / "README.md").write_text(readme)
    (root / "docs" / "twin.md").write_text(twin)
    return root


def _problems(root: Path, **kwargs: object) -> list[str]:
    found = check_docs.check(root, _help(), run=False, venv=root / ".venv", say=lambda _: None, **kwargs)
    return [str(problem) for problem in found]


def test_good_docs_pass(tmp_path: Path) -> None:
    assert _problems(_tree(tmp_path)) == []


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("(docs/twin.md)", "(docs/twim.md)", "README.md:3: link target 'docs/twim.md' does not exist"),
        ("(docs/img/car.png)", "(docs/img/cat.png)", "README.md:3: image target 'docs/img/cat.png' does not exist"),
        ("#topics-and-qos", "#topics", "README.md:3: link 'docs/twin.md#topics': docs/twin.md has no heading "
         "with anchor #topics"),
        ('"Topics and QoS"', '"QoS"', 'README.md:4: cites section "QoS" of docs/twin.md, which has no such heading'),
        ("`config/layout.json`", "`config/layuot.json`", "README.md:4: names config/layuot.json, which is not in "
         "the tree"),
        ("--out runs/fixed", "--output runs/fixed", "README.md:8: `lce-car bag repair --output`: lce-car bag repair "
         "--help has no --output"),
        ("lce-car sim --bag", "lce-car sim --bags", "README.md:7: `lce-car sim --bags`: lce-car sim --help has no "
         "--bags"),
        ("lce-car bag repair", "lce-car bags repair", "README.md:8: `lce-car bags`: no such subcommand"),
        ("# a run", "# a run [lnog]", "README.md:7: unknown marker [lnog]"),
        ("The layout", "As the G issue said, the layout", 'README.md:4: "the G issue" names an issue by a letter'),
    ],
)
def test_a_fault_in_the_readme_is_found(tmp_path: Path, old: str, new: str, expected: str) -> None:
    assert old in GOOD_README
    problems = _problems(_tree(tmp_path, readme=GOOD_README.replace(old, new)))
    assert len(problems) == 1, problems
    assert problems[0].startswith(expected), problems


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("(#the-twin)", "(#the-twins)", "docs/twin.md:5: link '#the-twins': docs/twin.md has no heading with anchor"),
        ('see "Topics and QoS"', 'see "Topics"', 'docs/twin.md:5: says see "Topics", but docs/twin.md has no such'),
        ("`sim --duration`", "`sim --length`", "docs/twin.md:5: `lce-car sim --length`: lce-car sim --help has no"),
        ('src="img/car.png"', 'src="img/bus.png"', "docs/twin.md:9: link target 'img/bus.png' does not exist"),
    ],
)
def test_a_fault_in_a_docs_page_is_found(tmp_path: Path, old: str, new: str, expected: str) -> None:
    assert old in GOOD_TWIN
    problems = _problems(_tree(tmp_path, twin=GOOD_TWIN.replace(old, new)))
    assert len(problems) == 1, problems
    assert problems[0].startswith(expected), problems


def test_a_page_no_other_page_names_is_found(tmp_path: Path) -> None:
    root = _tree(tmp_path)
    (root / "docs" / "fmu.md").write_text("# The FMU\n")
    assert _problems(root) == ["docs/fmu.md:1: no other page names docs/fmu.md (add it to README.md's "
                               '"Documentation" list)']


def test_a_synopsis_that_lacks_an_option_is_found(tmp_path: Path) -> None:
    twin = GOOD_TWIN + "\n```\nlce-car sim [--bag DIR] [--duration T]\n```\n"
    assert _problems(_tree(tmp_path, twin=twin)) == []
    problems = _problems(_tree(tmp_path / "short", twin=twin.replace(" [--duration T]", "")))
    assert problems == ["docs/twin.md:12: the synopsis of lce-car sim lacks --duration (in lce-car sim --help)"]
    examples = twin.replace(" [--duration T]", "\nlce-car sim --duration 5")  # two commands: examples
    assert _problems(_tree(tmp_path / "examples", twin=examples)) == []


def test_a_section_named_by_its_start_is_found_and_a_missing_one_is_not(tmp_path: Path) -> None:
    root = _tree(tmp_path)
    (root / "Makefile").write_text('# see docs/twin.md, "Simulator control"\n# and README, "DDS hygiene"\n')
    assert _problems(root) == ['Makefile:2: cites section "DDS hygiene" of README.md, which has no such heading '
                               "(its headings: Demo)"]


def test_code_in_a_block_or_span_is_not_a_link_and_a_url_is_not_checked(tmp_path: Path) -> None:
    readme = GOOD_README + "\n`[x](nowhere.md)` and [the web](https://example.org/nowhere.md)\n\n" \
        "```text\n[y](nowhere.md) see \"Nowhere\"\n```\n"
    assert _problems(_tree(tmp_path, readme=readme)) == []


def _readme_with(commands: str) -> str:
    return f"# Demo\n\nThe twin: docs/twin.md.\n\n```sh\n{commands}```\n"


def _run(root: Path, timeout_s: float = 60.0) -> tuple[list[str], list[str]]:
    said: list[str] = []
    found = check_docs.check(root, _help(), run=True, venv=root / ".venv", timeout_s=timeout_s, say=said.append)
    return [str(problem) for problem in found], said


def test_readme_commands_run_in_order_in_a_fresh_copy(tmp_path: Path) -> None:
    root = _tree(tmp_path, readme=_readme_with(
        "echo made > made.txt                # the first makes a file\n"
        "test -f made.txt && test ! -e runs/stale.txt   # the second uses it; runs/ is not copied\n"
        "test -f config/layout.json          # the tree's files are there\n"
        "python3 -c 'import sys; sys.exit(3)'   # a refusal [exit 3]\n"
        "timeout -s KILL 0.1 sleep 5          # killed, as the shell reports it [exit 137]\n"
        "sleep 600                           # until Ctrl-C [long]\n"
        "ros2 topic echo /odom               # [ros2]\n"))
    (root / "runs").mkdir()
    (root / "runs" / "stale.txt").write_text("an earlier run's")
    problems, said = _run(root)
    assert problems == []
    assert not (root / "made.txt").exists()  # the commands ran elsewhere
    assert [line.split(":")[0].strip() for line in said] == ["ran README.md"] * 5 + [
        "skipped [long] README.md", "skipped [ros2] README.md"]


def test_a_command_that_exits_otherwise_than_the_text_says_is_found(tmp_path: Path) -> None:
    root = _tree(tmp_path, readme=_readme_with(
        "test -f made.txt                    # needs a file no command made\n"
        "true                                # the text says it is refused [exit 2]\n"))
    problems, _ = _run(root)
    assert problems == [
        "README.md:6: `test -f made.txt` exited 1, the text says 0; its output ends: (nothing)",
        "README.md:7: `true` exited 0, the text says 2; its output ends: (nothing)",
    ]


def test_a_command_that_hangs_is_found(tmp_path: Path) -> None:
    root = _tree(tmp_path, readme=_readme_with("sleep 30\n"))
    problems, _ = _run(root, timeout_s=1.0)
    assert problems == ["README.md:6: `sleep 30` ran past 1 s (mark it [long] if it is meant to)"]


def test_main_prints_each_problem_and_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = _tree(tmp_path, readme=GOOD_README.replace("--bag runs/base", "--bags runs/base"))
    assert check_docs.main(["--root", str(root), "--no-run"]) == 1
    out = capsys.readouterr().out
    assert "README.md:7: `lce-car sim --bags`: lce-car sim --help has no --bags" in out
    (root / "README.md").write_text(GOOD_README)
    assert check_docs.main(["--root", str(root), "--no-run"]) == 0
