"""The docs check: README.md and docs/**/*.md say only what is true of this tree.

Run by ``scripts/check.sh`` (``make test``); exit 0 when every check passes, 1 when any fails,
each failure one line ``FILE:LINE: what is wrong``.

1. Every relative link and image (``[text](path)``, ``![alt](path)``, ``[ref]: path``,
   ``<img src=...>``) resolves to a file or directory, and its ``#anchor`` (also a bare
   ``#anchor`` on the same page) to a heading of the page it names (GitHub's anchors).
2. Every section a page cites in words exists: ``docs/twin.md, "QoS"`` or ``README, "..."``
   (a page, then a quoted heading), and ``see "Heading"`` (a heading of the same page).
3. Every repository path a code span names (``lce_car_ros/core/units.py``, ``config/``: a
   span whose first part is a top-level entry of the tree) exists.
4. Every option of an ``lce-car`` command in a code span or code block (``lce-car sim --bag``,
   ``lce-car bag repair --out``) is in that (sub)command's ``--help``.
5. Every command in README.md's ``sh`` code blocks runs, in order, in a temporary copy of the
   tree (the files a clone has; no ``.venv``, no ``runs/``), and exits with status 0 or the
   status its comment gives as ``[exit N]``. A command whose comment ends in ``[long]`` (minutes,
   or until Ctrl-C), ``[ros2]`` (needs the ROS 2 CLI) or ``[twin]`` (needs a twin running in
   another shell) is skipped and listed; ``--no-run`` skips this part.

Usage: python scripts/check_docs.py [--root DIR] [--venv DIR] [--no-run] [--timeout S]
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unicodedata
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote

REPO = Path(__file__).resolve().parent.parent
SKIP_MARKERS = ("long", "ros2", "twin")
COMMAND_TIMEOUT_S = 180.0
COMMAND_LANGUAGES = ("sh", "bash", "shell", "console")


@dataclass(frozen=True, order=True)
class Problem:
    """One failed check: where, and what is wrong."""

    path: str
    line: int
    message: str

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: {self.message}"


@dataclass(frozen=True)
class CodeBlock:
    """A fenced code block: its info string and its lines with their line numbers."""

    language: str
    lines: tuple[tuple[int, str], ...]


@dataclass(frozen=True)
class Span:
    """Inline code, or a markdown link, found in a page's prose."""

    line: int
    text: str


@dataclass
class Page:
    """One markdown page, split into prose (fenced blocks blanked) and code blocks."""

    path: Path
    name: str  # the path relative to the root, as messages give it
    text: str
    prose: str = ""
    blocks: list[CodeBlock] = field(default_factory=list)
    headings: list[tuple[int, str]] = field(default_factory=list)

    def __post_init__(self) -> None:
        prose_lines: list[str] = []
        fence: str | None = None
        language = ""
        block: list[tuple[int, str]] = []
        for number, line in enumerate(self.text.split("\n"), start=1):
            stripped = line.lstrip()
            if fence is None:
                opening = re.match(r"(`{3,}|~{3,})\s*([\w+-]*)", stripped)
                if opening:
                    fence, language, block = opening.group(1), opening.group(2).lower(), []
                    prose_lines.append("")
                    continue
                prose_lines.append(line)
                heading = re.match(r"(#{1,6})\s+(.*?)\s*#*\s*$", line)
                if heading:
                    self.headings.append((number, heading.group(2)))
            else:
                prose_lines.append("")
                if stripped.startswith(fence) and not stripped[len(fence):].strip():
                    self.blocks.append(CodeBlock(language, tuple(block)))
                    fence = None
                else:
                    block.append((number, line))
        self.prose = "\n".join(prose_lines)

    def line_of(self, offset: int) -> int:
        return self.prose.count("\n", 0, offset) + 1

    def code_spans(self) -> Iterator[Span]:
        """Inline code of the prose (one or more backticks; not across a blank line)."""
        for match in re.finditer(r"(`+)(?!`)(.+?)(?<!`)\1(?!`)", self.prose, re.DOTALL):
            body = match.group(2)
            if "\n\n" in body:
                continue
            yield Span(self.line_of(match.start()), " ".join(body.split()))

    def prose_without_code(self) -> str:
        """The prose with inline code blanked (newlines kept, so offsets keep their lines)."""
        return re.sub(r"(`+)(?!`)(.+?)(?<!`)\1(?!`)",
                      lambda m: re.sub(r"[^\n]", " ", m.group(0)), self.prose, flags=re.DOTALL)

    def anchors(self) -> set[str]:
        slugs: set[str] = set()
        counts: dict[str, int] = {}
        for _, title in self.headings:
            slug = github_slug(title)
            n = counts.get(slug, 0)
            counts[slug] = n + 1
            slugs.add(slug if n == 0 else f"{slug}-{n}")
        return slugs

    def has_section(self, title: str) -> bool:
        """Whether a heading is ``title``, or ``title`` followed by ``(...)`` or ``: ...``
        ("Simulator control" names "Simulator control (simulation_interfaces)")."""
        wanted = normal_title(title)
        for _, heading in self.headings:
            have = normal_title(heading)
            if have == wanted or have.startswith((f"{wanted} (", f"{wanted}: ")):
                return True
        return False


def plain_heading(title: str) -> str:
    """A heading's text as rendered: no inline-code backticks, link targets or emphasis."""
    title = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", title)
    return re.sub(r"[`*]", "", title)


def github_slug(title: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    kept = []
    for char in plain_heading(title).strip().lower():
        category = unicodedata.category(char)
        if char in " -_" or category[0] in "LNM":
            kept.append("-" if char == " " else char)
    return "".join(kept)


def normal_title(title: str) -> str:
    return " ".join(plain_heading(title).split()).casefold()


# --- links -------------------------------------------------------------------------------

LINK = re.compile(r"(!?)\[((?:[^\[\]]|\[[^\]]*\])*)\]\(\s*<?([^)\s>]*)>?(?:\s+[\"'(][^)]*)?\)")
REFERENCE_DEFINITION = re.compile(r"^ {0,3}\[([^\]]+)\]:\s*<?(\S+?)>?(?:\s.*)?$", re.MULTILINE)
HTML_TARGET = re.compile(r"<(?:img|a|source)\b[^>]*?\b(?:src|href)\s*=\s*[\"']([^\"']+)[\"']", re.IGNORECASE)
SCHEME = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:|^//")


def link_targets(page: Page) -> Iterator[tuple[int, str, str]]:
    """(line, kind, target) of every link, image and reference definition in the prose."""
    prose = page.prose_without_code()
    for match in LINK.finditer(prose):
        yield page.line_of(match.start()), "image" if match.group(1) else "link", match.group(3)
    for match in REFERENCE_DEFINITION.finditer(prose):
        yield page.line_of(match.start()), "link", match.group(2)
    for match in HTML_TARGET.finditer(prose):
        yield page.line_of(match.start()), "link", match.group(1)


def check_links(page: Page, pages: dict[Path, Page], root: Path) -> Iterator[Problem]:
    for line, kind, target in link_targets(page):
        if not target or SCHEME.match(target):
            continue
        path_part, _, anchor = target.partition("#")
        resolved = page.path if not path_part else (page.path.parent / unquote(path_part)).resolve()
        if path_part and not resolved.exists():
            yield Problem(page.name, line, f"{kind} target {target!r} does not exist "
                          f"(looked for {relative(resolved, root)})")
            continue
        if anchor:
            target_page = pages.get(resolved) or (load_page(resolved, root) if resolved.suffix == ".md" else None)
            if target_page is None:
                yield Problem(page.name, line, f"{kind} {target!r}: an anchor on a file that is not a markdown page")
            elif unquote(anchor).lower() not in target_page.anchors():
                yield Problem(page.name, line, f"{kind} {target!r}: {target_page.name} has no heading with "
                              f"anchor #{anchor} (its anchors: {', '.join(sorted(target_page.anchors()))})")


# --- sections cited in words --------------------------------------------------------------

# `docs/twin.md`, "QoS" / docs/twin.md "QoS" / README, "DDS hygiene"
CITED_IN_PAGE = re.compile(
    r"`?(?P<page>(?:[\w.-]+/)*[\w.-]+\.md|README)`?,?[ \t\n]+\"(?P<title>[^\"\n]{1,80})\"")
# see "Heading" (a heading of the same page)
CITED_HERE = re.compile(r"\b[Ss]ee[ \t\n]+\"(?P<title>[^\"\n]{1,80})\"")


def cited_page(name: str, page: Page, root: Path) -> Path:
    if name == "README":
        name = "README.md"
    for base in (page.path.parent, root, root / "docs"):
        candidate = (base / name).resolve()
        if candidate.exists():
            return candidate
    return (root / name).resolve()


def check_cited_sections(page: Page, pages: dict[Path, Page], root: Path) -> Iterator[Problem]:
    for match in CITED_IN_PAGE.finditer(page.prose):
        line = page.line_of(match.start())
        target = cited_page(match.group("page"), page, root)
        target_page = pages.get(target) or load_page(target, root)
        title = match.group("title")
        if target_page is None:
            yield Problem(page.name, line, f"cites section \"{title}\" of {match.group('page')}, "
                          "which does not exist")
        elif not target_page.has_section(title):
            yield Problem(page.name, line, f"cites section \"{title}\" of {target_page.name}, which has no "
                          f"such heading (its headings: {headings_list(target_page)})")
    for match in CITED_HERE.finditer(page.prose_without_code()):
        title = match.group("title")
        if not page.has_section(title):
            yield Problem(page.name, page.line_of(match.start()), f"says see \"{title}\", but {page.name} has "
                          f"no such heading (its headings: {headings_list(page)})")


# The sources cite sections too, in comments and docstrings (`docs/twin.md, "Snapshots"`).
SOURCE_DIRS = ("lce_car_ros", "scripts", "test", "benchmarks", "launch")
SOURCE_FILES = ("Makefile", "setup.py")
NOT_SCANNED = ("scripts/check_docs.py", "test/test_docs.py")  # their examples are not citations
CITED_IN_SOURCE = re.compile(
    r"`?(?P<page>(?:[\w.-]+/)*[\w.-]+\.md|README)`?,?[ \t\n#]+\"(?P<title>[^\"\n]{1,80})\"")


def source_files(root: Path) -> Iterator[Path]:
    for name in SOURCE_DIRS:
        for path in sorted((root / name).rglob("*")):
            if path.suffix in (".py", ".sh") and relative(path, root) not in NOT_SCANNED:
                yield path
    for name in SOURCE_FILES:
        if (root / name).is_file():
            yield root / name


def check_source_citations(root: Path, pages: dict[Path, Page]) -> Iterator[Problem]:
    """Sections of README.md and docs/ that the sources cite (not pages outside them)."""
    for path in source_files(root):
        text = path.read_text(encoding="utf-8", errors="replace")
        for match in CITED_IN_SOURCE.finditer(text):
            line = text.count("\n", 0, match.start()) + 1
            name = match.group("page")
            name = "README.md" if name == "README" else name
            target = next(((root / base / name).resolve() for base in ("", "docs")
                           if (root / base / name).resolve() in pages), None)
            title = match.group("title")
            if target is None:
                yield Problem(relative(path, root), line, f"cites section \"{title}\" of {name}, which is not "
                              "README.md or a page of docs/")
            elif not pages[target].has_section(title):
                yield Problem(relative(path, root), line, f"cites section \"{title}\" of {pages[target].name}, "
                              f"which has no such heading (its headings: {headings_list(pages[target])})")


def headings_list(page: Page) -> str:
    return "; ".join(plain_heading(title) for _, title in page.headings) or "none"


# --- pages no other page names ----------------------------------------------------------


def check_orphans(pages: dict[Path, Page]) -> Iterator[Problem]:
    """Every page of docs/ is named (``docs/x.md``, or linked) by README.md or another page."""
    for page in pages.values():
        if page.name == "README.md":
            continue
        file_name = page.path.name
        if not any(file_name in other.text for other in pages.values() if other is not page):
            yield Problem(page.name, 1, f"no other page names {page.name} (add it to README.md's "
                          "\"Documentation\" list)")


# --- issues named by a letter -------------------------------------------------------------

LETTER_ISSUE = re.compile(r"\b[Tt]he [A-Z] issue\b")


def check_issue_names(page: Page) -> Iterator[Problem]:
    """"The G issue" was a name in one working session; a reader has the numbered issues."""
    for match in LETTER_ISSUE.finditer(page.prose_without_code()):
        yield Problem(page.name, page.line_of(match.start()), f"\"{match.group(0)}\" names an issue by a "
                      "letter that a reader cannot look up (give its number, or say what it did)")


# --- repository paths in code spans ---------------------------------------------------------

PATH_SPAN = re.compile(r"^\.?/?(?P<path>[\w.-]+(?:/[\w.-]+)*/?)$")


def check_paths(page: Page, root: Path, top_level: set[str]) -> Iterator[Problem]:
    for span in page.code_spans():
        match = PATH_SPAN.match(span.text)
        if not match or "/" not in match.group("path"):
            continue
        path = match.group("path")
        if path.split("/", 1)[0] not in top_level:
            continue
        if not (root / path).exists():
            yield Problem(page.name, span.line, f"names {path}, which is not in the tree")


# --- lce-car options ------------------------------------------------------------------------


class HelpIndex:
    """The ``--help`` of each ``lce-car`` (sub)command, from its argparse parsers."""

    def __init__(self, parser: argparse.ArgumentParser) -> None:
        self._parsers: dict[tuple[str, ...], argparse.ArgumentParser] = {}
        self._walk((), parser)
        self._flags: dict[tuple[str, ...], frozenset[str]] = {}

    def _walk(self, path: tuple[str, ...], parser: argparse.ArgumentParser) -> None:
        self._parsers[path] = parser
        for action in parser._actions:  # argparse keeps its subparsers among its actions
            if isinstance(action, argparse._SubParsersAction):
                for name, child in action.choices.items():
                    self._walk((*path, name), child)

    def options(self, path: tuple[str, ...]) -> frozenset[str]:
        """The long options (shown in --help) that the (sub)command's parser itself declares."""
        return frozenset(option for action in self._parsers[path]._actions if action.help != argparse.SUPPRESS
                         for option in action.option_strings if option.startswith("--"))

    def paths(self) -> set[tuple[str, ...]]:
        return set(self._parsers)

    def children(self, path: tuple[str, ...]) -> set[str]:
        return {p[-1] for p in self._parsers if len(p) == len(path) + 1 and p[:-1] == path}

    def flags(self, path: tuple[str, ...]) -> frozenset[str]:
        if path not in self._flags:
            shown = self._parsers[path].format_help()
            self._flags[path] = frozenset(re.findall(r"(?<![\w-])(--[A-Za-z][\w-]*)", shown))
        return self._flags[path]


def lce_car_help() -> HelpIndex:
    """The tree's own ``lce-car`` parsers (every subcommand's module imported)."""
    sys.path.insert(0, str(REPO))
    from lce_car_ros.cli.main import build_parser  # noqa: PLC0415 - the tree's, after the path is set

    return HelpIndex(build_parser())


COMMAND_END = {";", "&&", "||", "|", ">", ">>", "2>", "&", "--ros-args", "--"}


def command_words(text: str) -> Iterator[list[str]]:
    """The words after each ``lce-car`` in ``text``, up to the end of that command."""
    words = text.split()
    for i, word in enumerate(words):
        if word.rstrip("`'\"").split("/")[-1] != "lce-car":
            continue
        depth = 0
        taken: list[str] = []
        for following in words[i + 1:]:
            if following.startswith("#") or (depth == 0 and following in COMMAND_END):
                break
            depth += following.count("[") - following.count("]")
            taken.append(following)
        yield taken


def check_options(page: Page, help_index: HelpIndex) -> Iterator[Problem]:
    places: list[tuple[int, str]] = [(span.line, span.text) for span in page.code_spans()]
    for block in page.blocks:
        places.extend(joined_lines(block))
    subcommands = help_index.children(())
    for line, text in places:
        for words in command_words(text):
            yield from check_command(page.name, line, words, help_index)
    for span in page.code_spans():  # `sim --no-record`: a subcommand named without lce-car
        words = span.text.split()
        if words and words[0] in subcommands and "lce-car" not in words:
            yield from check_command(page.name, span.line, words, help_index)


def check_synopses(page: Page, help_index: HelpIndex) -> Iterator[Problem]:
    """A code block that holds one command, ``lce-car SUB ... [--option ...]`` (its further lines
    indented), is SUB's synopsis: it names every option of ``lce-car SUB --help``."""
    for block in page.blocks:
        if not block.lines:
            continue
        line, first = block.lines[0]
        words = first.split()
        if len(words) < 2 or words[0] != "lce-car" or "[-" not in first:
            continue
        if any(text.strip() and not text[:1].isspace() for _, text in block.lines[1:]):
            continue  # more than one command: a list of examples, not one command's synopsis
        path = tuple(w for w in words[1:3] if re.fullmatch(r"[a-z][a-z0-9-]*", w))
        while path and path not in help_index.paths():
            path = path[:-1]
        if not path:
            continue
        text = " ".join(text for _, text in block.lines)
        named = set(re.findall(r"(?<![\w-])(--[A-Za-z][\w-]*)", text))
        missing = sorted(help_index.options(path) - named - {"--help"})
        if missing:
            command = " ".join(("lce-car", *path))
            yield Problem(page.name, line, f"the synopsis of {command} lacks {', '.join(missing)} "
                          f"(in {command} --help)")


def check_command(name: str, line: int, words: list[str], help_index: HelpIndex) -> Iterator[Problem]:
    path: tuple[str, ...] = ()
    for word in words:
        bare = word.strip("[](){}`'\",.:;")
        children = help_index.children(path)
        if bare.startswith("-") or not children:
            break
        if not re.fullmatch(r"[a-z][a-z0-9-]*", bare):
            if not path:
                return  # `lce-car COMMAND --help`, `lce-car <sub>`: no one subcommand named
            break
        if bare not in children:
            if path:
                break  # an argument (NODE, a bag), not a subcommand
            yield Problem(name, line, f"`lce-car {bare}`: no such subcommand (lce-car has: "
                          f"{', '.join(sorted(children))})")
            return
        path = (*path, bare)
    known = help_index.flags(path)
    for word in words:
        for flag in re.findall(r"(?<![\w-])(--[A-Za-z][\w-]*)", word):
            if flag not in known:
                command = " ".join(("lce-car", *path))
                yield Problem(name, line, f"`{command} {flag}`: {command} --help has no {flag} "
                              f"(it has: {', '.join(sorted(known))})")


def joined_lines(block: CodeBlock) -> Iterator[tuple[int, str]]:
    """A code block's lines with shell continuations (a trailing backslash) joined."""
    pending: list[str] = []
    start = 0
    for number, line in block.lines:
        if not pending:
            start = number
        if line.rstrip().endswith("\\"):
            pending.append(line.rstrip()[:-1])
            continue
        pending.append(line)
        yield start, " ".join(pending)
        pending = []
    if pending:
        yield start, " ".join(pending)


# --- README's commands --------------------------------------------------------------------


@dataclass(frozen=True)
class ReadmeCommand:
    """One command of README.md: where, the shell text, its markers, the exit it must give."""

    line: int
    shell: str
    skip: str | None
    exit_status: int


def split_comment(line: str) -> tuple[str, str]:
    """A shell line's command and its trailing comment (an unquoted ``#`` after a blank)."""
    quote: str | None = None
    for i, char in enumerate(line):
        if quote:
            if char == quote:
                quote = None
        elif char in "'\"":
            quote = char
        elif char == "#" and (i == 0 or line[i - 1].isspace()):
            return line[:i].rstrip(), line[i + 1:].strip()
    return line.rstrip(), ""


def readme_commands(page: Page) -> Iterator[ReadmeCommand | Problem]:
    for block in page.blocks:
        if block.language not in COMMAND_LANGUAGES:
            continue
        for line, text in joined_lines(block):
            shell, comment = split_comment(text)
            if not shell.strip():
                continue
            markers = re.findall(r"\[([a-z0-9 ]+)\]\s*", comment)
            skip = next((m for m in markers if m in SKIP_MARKERS), None)
            status = 0
            for marker in markers:
                exit_marker = re.fullmatch(r"exit (\d+)", marker)
                if exit_marker:
                    status = int(exit_marker.group(1))
                elif marker not in SKIP_MARKERS:
                    yield Problem(page.name, line, f"unknown marker [{marker}] (allowed: "
                                  f"{', '.join(f'[{m}]' for m in SKIP_MARKERS)}, [exit N])")
            yield ReadmeCommand(line, shell.strip(), skip, status)


NOT_IN_A_CLONE = {".git", ".venv", "build", "runs", ".cache", "__pycache__"}


def clone_files(root: Path) -> list[str]:
    """The files a clone of ``root`` would have: tracked, or new and not ignored (without git:
    every file outside the usual build outputs)."""
    try:
        listed = subprocess.run(["git", "-C", str(root), "ls-files", "-z", "--cached", "--others",
                                 "--exclude-standard"], capture_output=True, check=True).stdout
        return [n for n in listed.decode().split("\0") if n]
    except (OSError, subprocess.CalledProcessError):
        return [str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()
                and not NOT_IN_A_CLONE & set(p.relative_to(root).parts)]


def fresh_copy(root: Path, into: Path) -> None:
    """The files a clone of ``root`` has, copied ``into``."""
    for name in clone_files(root):
        source = root / name
        if source.is_file():
            target = into / name
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)


def run_readme(page: Page, root: Path, venv: Path, timeout_s: float,
               say: Callable[[str], None]) -> Iterator[Problem]:
    """README's commands, in order, in a fresh copy of the tree."""
    env = dict(os.environ)
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["VIRTUAL_ENV"] = str(venv)
    env["AMENT_PREFIX_PATH"] = str(venv)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("PYTHONHASHSEED", "0")
    env["MPLBACKEND"] = "Agg"
    if "NUMBA_CACHE_DIR" in env:  # check.sh gives a relative one; the commands run elsewhere
        env["NUMBA_CACHE_DIR"] = os.path.abspath(env["NUMBA_CACHE_DIR"])
    with tempfile.TemporaryDirectory(prefix="check_docs-") as scratch:
        work = Path(scratch) / "clone"
        work.mkdir()
        fresh_copy(root, work)
        for item in readme_commands(page):
            if isinstance(item, Problem):
                yield item
                continue
            if item.skip:
                say(f"  skipped [{item.skip}] {page.name}:{item.line}: {item.shell}")
                continue
            start = time.monotonic()
            status, output = run_shell(item.shell, work, env, timeout_s)
            took = time.monotonic() - start
            if status is None:
                yield Problem(page.name, item.line, f"`{item.shell}` ran past {timeout_s:g} s "
                              "(mark it [long] if it is meant to)")
                continue
            say(f"  ran {page.name}:{item.line} ({took:.1f} s, exit {status}): {item.shell}")
            if status != item.exit_status:
                tail = " | ".join(output.strip().splitlines()[-3:])
                yield Problem(page.name, item.line, f"`{item.shell}` exited {status}, the text says "
                              f"{item.exit_status}; its output ends: {tail or '(nothing)'}")


def run_shell(shell: str, cwd: Path, env: dict[str, str], timeout_s: float) -> tuple[int | None, str]:
    """Exit status (None: killed at the timeout, with every process it started) and output."""
    with subprocess.Popen(["bash", "-c", shell], cwd=cwd, env=env, stdin=subprocess.DEVNULL,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          start_new_session=True) as child:
        try:
            output, _ = child.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(child.pid, signal.SIGKILL)
            child.communicate()
            return None, ""
        # killed by signal N: -N here, 128 + N as the shell (and the docs) give it
        return (128 - child.returncode if child.returncode < 0 else child.returncode), output


# --- the check ------------------------------------------------------------------------------


def relative(path: Path, root: Path) -> str:
    try:
        return str(path.relative_to(root))
    except ValueError:
        return str(path)


def load_page(path: Path, root: Path) -> Page | None:
    if not path.is_file():
        return None
    return Page(path, relative(path, root), path.read_text(encoding="utf-8"))


def doc_pages(root: Path) -> list[Page]:
    paths = [root / "README.md", *sorted((root / "docs").rglob("*.md"))]
    return [page for path in paths if (page := load_page(path.resolve(), root.resolve())) is not None]


def check(root: Path, help_index: HelpIndex, *, run: bool, venv: Path, timeout_s: float = COMMAND_TIMEOUT_S,
          say: Callable[[str], None] = lambda line: print(line, flush=True)) -> list[Problem]:
    """Every check on ``root``'s README.md and docs/; the problems found, in page order."""
    root = root.resolve()
    pages = {page.path: page for page in doc_pages(root)}
    top_level = {name.split("/", 1)[0] for name in clone_files(root)}
    problems: list[Problem] = []
    for page in pages.values():
        found: Iterable[Problem] = (*check_links(page, pages, root), *check_cited_sections(page, pages, root),
                                    *check_paths(page, root, top_level), *check_options(page, help_index),
                                    *check_synopses(page, help_index), *check_issue_names(page))
        problems.extend(sorted(set(found)))
    problems.extend(check_orphans(pages))
    problems.extend(check_source_citations(root, pages))
    readme = pages.get(root / "README.md")
    if readme is not None:
        if run:
            problems.extend(run_readme(readme, root, venv, timeout_s, say))
        else:
            problems.extend(p for p in readme_commands(readme) if isinstance(p, Problem))
    return problems


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="check_docs", description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", type=Path, default=REPO, help="the tree whose docs are checked")
    parser.add_argument("--venv", type=Path, default=None, help="the environment the README's commands use "
                        "(default: ROOT/.venv)")
    parser.add_argument("--no-run", action="store_true", help="do not run README.md's commands")
    parser.add_argument("--timeout", type=float, default=COMMAND_TIMEOUT_S, help="seconds one README command "
                        "may take (default %(default)s)")
    args = parser.parse_args(argv)
    start = time.monotonic()
    venv = (args.venv or args.root / ".venv").resolve()
    problems = check(args.root, lce_car_help(), run=not args.no_run, venv=venv, timeout_s=args.timeout)
    for problem in problems:
        print(problem)
    took = time.monotonic() - start
    print(f"check_docs: {len(problems)} problem(s) ({took:.0f} s)", file=sys.stderr if problems else sys.stdout)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
