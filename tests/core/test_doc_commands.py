"""Meta-test: every ``intermash ...`` command line in README.md and docs/*.md parses with the real CLI parser.

The command lines are taken from fenced shell blocks (``bash``, ``sh``, ``console``, ``text`` or no language;
``\\`` continuations joined, ``#`` comments dropped, a ``$ `` prompt or a diagram's ``|`` arrow before the
command ignored, ``VAR=value`` prefixes and ``srun ...`` launchers skipped, ``$VAR`` expanded from assignments
earlier in the same block) and from inline code spans that start with ``intermash ``. Each is parsed with
``intermash_core.cli.build_parser()``, the parser ``main()`` uses: parsed only, never run. Doc notation:

* ``a|b|c`` and ``a / b / c`` are alternatives: each is parsed.
* ``[--opt VALUE]`` is an optional part: it is parsed as given.
* Placeholders (``NAME``, ``PATH``, ``H``, ``<hand>``, ``key=value``, ``...``, an unset ``$VAR``) stand for a
  value: parsed as a string; where the parser wants a choice or a number, its first choice or ``1`` is put in
  their place. A bare ``...`` marks elided arguments: it may also be left out, and the command may then lack
  required arguments (``partial``).
* An inline span may name a command with only some of its arguments (``intermash eval --workers 2``): missing
  required arguments are accepted there (``mention``); every option it names must still exist.

What must hold everywhere: the subcommands exist, every option named is an option of that subcommand (exact
name: no abbreviations), every concrete choice is valid. For ``intermash train PRESET key=value`` the preset
must exist and the overrides must load into ``TrainConfig`` (``load_config``, no training); the ``key=value``
overrides of ``quickstart``, ``data synth``, ``data refine`` and the representation options of ``encode`` are
loaded into their config classes the same way, and ``--ik`` / ``--sampling`` keys must be fields of ``IKConfig``
/ ``SamplingConfig``. A renamed or removed option fails the test with the file, line and command.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import itertools
import re
import shlex
from functools import lru_cache
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SHELL_LANGS = {"", "bash", "sh", "shell", "console", "text"}
LAUNCHERS = {"srun", "env", "nice", "time", "timeout", "mpirun"}
_FENCE = re.compile(r"^\s*(?P<fence>`{3,}|~{3,})\s*(?P<info>[^`]*)$")
_CODE_SPAN = re.compile(r"(?<!`)(?P<ticks>`+)(?!`)(?P<body>(?:(?!\n\s*\n).)+?)(?<!`)(?P=ticks)(?!`)", re.S)
_ASSIGN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*=")
_VAR = re.compile(r"\$\{(\w+)\}|\$(\w+)")
_ALTERNATIVES = re.compile(r"^[\w.-]+(\|[\w.-]+)+$")
_UPPER = re.compile(r"^[A-Z][A-Z0-9_]*$")


def doc_files() -> list[Path]:
    return [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


@dataclasses.dataclass
class Extracted:
    """What one markdown file holds."""

    commands: list  # of DocCommand
    errors: list[str]  # lines that are not shell
    skipped: list[str]  # shell commands that mention `intermash` but do not run it first (not parsed)


@dataclasses.dataclass
class DocCommand:
    """One ``intermash ...`` command line of a doc."""

    file: str
    line: int
    source: str  # "fence" or "inline"
    text: str  # as written (continuations joined)
    argv: list[str]  # after ``intermash``, variables expanded

    def where(self) -> str:
        return f"{self.file}:{self.line} ({self.source}) `{self.text}`"


# -- extraction --------------------------------------------------------------------------------------------------
def _commands_in(
    text: str, variables: dict[str, str], skipped: list[str] | None = None
) -> list[list[str]] | str:
    """The ``intermash`` argv lists of one shell line (``variables`` gains its assignments); a string on error.

    A command whose words hold ``intermash`` but not in command position goes to ``skipped``.
    """
    s = text.strip()
    s = re.sub(r"^\$\s+", "", s)  # a prompt
    s = re.sub(r"^\|\s*", "", s)  # a data-flow diagram's arrow
    try:
        tokens = shlex.split(s, comments=True)
    except ValueError as exc:
        return f"not a shell line ({exc})"
    segments, cur = [], []
    for t in tokens:
        if t in {"|", "||", "&&", ";"}:
            segments.append(cur)
            cur = []
        else:
            cur.append(t)
    segments.append(cur)
    out = []
    for seg in segments:
        i, assigns = 0, {}
        while i < len(seg) and (_ASSIGN.match(seg[i]) or seg[i] == "export"):
            if seg[i] != "export":
                k, _, v = seg[i].partition("=")
                assigns[k] = v
            i += 1
        if i == len(seg):
            variables.update(assigns)  # a line of assignments: later lines of the block may use them
            continue
        if seg[i] in LAUNCHERS and "intermash" in seg[i:]:
            i = seg.index("intermash", i)
        if seg[i] != "intermash":
            if "intermash" in seg and skipped is not None:
                skipped.append(" ".join(seg))
            continue

        def expand(t: str) -> str:
            return _VAR.sub(lambda m: variables.get(m[1] or m[2], m[0]), t)

        out.append([expand(t) for t in seg[i + 1 :]])
    return out


def extract(path: Path, root: Path = REPO) -> Extracted:
    """Every ``intermash`` command of one markdown file, the lines that are not shell, the commands skipped."""
    rel = str(path.relative_to(root))
    lines = path.read_text().splitlines()
    found: list[DocCommand] = []
    errors: list[str] = []
    skipped: list[str] = []
    outside: list[str] = []  # the text outside fences, line for line (fenced lines blanked)
    fence, lang, variables = None, "", {}
    pending: tuple[int, str] | None = None

    def finish(n: int, text: str) -> None:
        if "intermash" not in text and not _ASSIGN.match(text.strip()):
            return  # a line that neither runs intermash nor sets a variable
        skip: list[str] = []
        got = _commands_in(text, variables, skip)
        if isinstance(got, str):
            errors.append(f"{rel}:{n}: {got}: {text}")
            return
        skipped.extend(f"{rel}:{n}: {x}" for x in skip)
        for argv in got:
            found.append(DocCommand(rel, n, "fence", " ".join(text.split()), argv))

    for n, line in enumerate(lines, 1):
        m = _FENCE.match(line)
        if fence is None and m:
            fence = m["fence"]
            info = m["info"].strip()
            lang = info.split()[0].lower() if info else ""
            variables = {}
            outside.append("")
            continue
        if fence is not None:
            outside.append("")
            if m and m["fence"][0] == fence[0] and len(m["fence"]) >= len(fence) and not m["info"].strip():
                if pending is not None:
                    finish(*pending)
                    pending = None
                fence = None
                continue
            if lang not in SHELL_LANGS:
                continue
            text = line.rstrip()
            cont = text.endswith("\\") and not text.endswith("\\\\")
            if cont:
                text = text[:-1]
            pending = (pending[0], pending[1] + " " + text) if pending is not None else (n, text)
            if not cont:
                finish(*pending)
                pending = None
        else:
            outside.append(line)
    body = "\n".join(outside)
    for m in _CODE_SPAN.finditer(body):
        code = " ".join(m["body"].replace("\\|", "|").split())
        if not code.startswith("intermash "):
            continue
        n = body.count("\n", 0, m.start()) + 1
        got = _commands_in(code, {})
        if isinstance(got, str):
            errors.append(f"{rel}:{n}: {got}: {code}")
            continue
        for argv in got:
            found.append(DocCommand(rel, n, "inline", code, argv))
    return Extracted(found, errors, skipped)


# -- doc notation ------------------------------------------------------------------------------------------------
def _is_placeholder(t: str) -> bool:
    return (
        "..." in t
        or bool(_UPPER.match(t))
        or bool(re.search(r"<[^<>]+>", t))
        or t == "key=value"
        or bool(_VAR.search(t))  # a variable no line of the block set
    )


def variants(argv: list[str]) -> list[list[tuple[str, bool]]]:
    """``argv`` with optional brackets removed and alternatives expanded; each token with its placeholder flag."""
    toks, in_group = [], False
    for t in argv:
        if t.startswith("[-"):
            t, in_group = t[1:], True
        if in_group and t.endswith("]"):
            t, in_group = t[:-1], False
        toks.append(t)
    while "/" in toks[1:-1]:  # "add / check / show" -> "add|check|show"
        i = toks.index("/", 1)
        toks[i - 1 : i + 2] = [f"{toks[i - 1]}|{toks[i + 1]}"]
    choices = [t.split("|") if _ALTERNATIVES.match(t) else [t] for t in toks]
    out = []
    for combo in itertools.islice(itertools.product(*choices), 64):
        out.append([(t, _is_placeholder(t)) for t in combo])
    return out


# -- parsing -----------------------------------------------------------------------------------------------------
@lru_cache(maxsize=1)
def parser() -> argparse.ArgumentParser:
    from intermash_core.cli import build_parser

    return build_parser()


def _try_parse(p: argparse.ArgumentParser, argv: list[str]):
    """``(namespace, None)`` or ``(None, message)``: argparse's error, without exiting."""
    from intermash_core.cli import parse_arguments

    err, out = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            return parse_arguments(p, argv), None  # as main() parses
    except SystemExit as exc:
        if exc.code == 0:  # --help
            return argparse.Namespace(), None
        msg = err.getvalue().strip().splitlines()
        return None, (msg[-1] if msg else f"exit {exc.code}")


def leaf(p: argparse.ArgumentParser, argv: list[str]):
    """The parser of the subcommand ``argv`` names, the subcommand path, and the index of its first argument."""
    path, i = [], 0
    while True:
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            break
        while i < len(argv) and argv[i].startswith("-"):
            i += 1  # the options of a command group take no values
        if i >= len(argv) or argv[i] not in subs[0].choices:
            break
        p = subs[0].choices[argv[i]]
        path.append(argv[i])
        i += 1
    return p, path, i


def unknown_options(argv: list[str]) -> list[str]:
    """The options ``argv`` names that its subcommand (or a group above it) does not have (exact names)."""
    top = parser()
    p, _, start = leaf(top, argv)
    bad = []
    for k, t in enumerate(argv):
        if t == "--":
            break
        if not t.startswith("-") or t == "-" or re.fullmatch(r"-\d+(\.\d*)?", t):
            continue
        opt = t.split("=", 1)[0]
        known = (p if k >= start else top)._option_string_actions
        if opt not in known:
            bad.append(opt)
    return bad


_CHOICE = re.compile(r"invalid choice: '(?P<bad>.*?)' \(choose from (?P<choices>.*)\)")
_VALUE = re.compile(r"invalid \w+ value: '(?P<bad>.*?)'")


def parse(tokens: list[tuple[str, bool]]):
    """Parse one variant, putting valid values in place of placeholders where the parser needs them.

    Returns ``(namespace or None, error or None, argv)``.
    """
    toks = list(tokens)
    for _ in range(4 * len(toks) + 4):
        argv = [t for t, _ in toks]
        ns, err = _try_parse(parser(), argv)
        if err is None:
            return ns, None, argv
        ph = [i for i, (_, is_ph) in enumerate(toks) if is_ph]
        m = _CHOICE.search(err) or _VALUE.search(err)
        hit = [i for i in ph if m and toks[i][0] == m["bad"]]
        if m and hit:
            if "choices" in m.groupdict():
                first = m["choices"].split(",")[0].strip().strip("'\"")
                toks[hit[0]] = (first, True)
            else:
                toks[hit[0]] = ("1", True)
            continue
        elided = [i for i, (t, _) in enumerate(toks) if t == "..."]
        if elided and ("unrecognized arguments" in err or "invalid choice" in err):
            del toks[elided[0]]  # the elision stands for arguments, not for a value
            continue
        return None, err, argv
    return None, err, argv


# -- key=value options -------------------------------------------------------------------------------------------
def _load(schema, files, overrides) -> str | None:
    from intermash_core.config import load_config
    from intermash_core.errors import IntermashError

    try:
        load_config(schema, files, overrides)
    except IntermashError as exc:
        return str(exc)
    return None


def _fields(schema, items: list[str], flag: str) -> str | None:
    names = {f.name for f in dataclasses.fields(schema)}
    for item in items:
        key = item.partition("=")[0].strip()
        if key.split(".")[0] not in names:
            return (
                f"{flag} {item!r}: {key!r} is not a field of {schema.__name__} ({', '.join(sorted(names))})"
            )
    return None


def config_problems(path: list[str], ns, placeholders: set[str], counts: dict) -> list[str]:
    """What the command's presets and ``key=value`` options get wrong (checked without running anything)."""
    concrete = lambda items: [o for o in items if o not in placeholders]  # noqa: E731
    problems: list[str] = []
    if path == ["train"]:
        from intermash_dit.cli import CONFIG_DIR
        from intermash_dit.lit import TrainConfig

        config, overrides, files = ns.config, list(ns.overrides), []
        if config is not None and "=" in config:  # as _cmd_train reads it
            config, overrides = None, [config, *overrides]
        if config is not None and config in placeholders:
            counts["train presets left as placeholders"] += 1
        elif config is not None:
            preset = CONFIG_DIR / f"{config}.yaml"
            if preset.is_file():
                files = [preset]
                counts["train presets checked"] += 1
            elif Path(config).is_file():
                files = [Path(config)]
            else:
                presets = sorted(q.stem for q in CONFIG_DIR.glob("*.yaml"))
                problems.append(f"train: {config!r} is neither a preset ({', '.join(presets)}) nor a file")
        if concrete(overrides) and not problems:
            counts["key=value sets loaded"] += 1
            if err := _load(TrainConfig, files, concrete(overrides)):
                problems.append(err)
    elif path in (["quickstart"], ["data", "synth"], ["data", "refine"]):
        if path == ["quickstart"]:
            from intermash_pipeline.quickstart import QuickstartConfig as schema
        elif path == ["data", "synth"]:
            from intermash_synth.job import SynthJobConfig as schema
        else:
            from intermash_synth.refine import RefineConfig as schema
        if concrete(ns.overrides):
            counts["key=value sets loaded"] += 1
            if err := _load(schema, [], concrete(ns.overrides)):
                problems.append(err)
    elif path == ["encode"] and concrete(ns.options):
        from intermash_core.errors import UnknownComponentError
        from intermash_core.registry import get_registry

        try:
            comp = get_registry().get("representations", ns.representation)
        except UnknownComponentError:
            counts[f"encode options not checked (representation {ns.representation!r} not installed)"] += 1
        else:
            counts["key=value sets loaded"] += 1
            if comp.config is None:
                problems.append(f"representation {comp.name!r} takes no options")
            elif err := _load(comp.config, [], concrete(ns.options)):
                problems.append(err)
    for flag, dest in (("--ik", "ik"), ("--sampling", "sampling")):
        items = concrete(getattr(ns, dest, None) or [])
        if items:
            if dest == "ik":
                from intermash_ik.ik import IKConfig as schema
            else:
                from intermash_dit.generator import SamplingConfig as schema
            counts[f"{flag} sets checked"] += 1
            if err := _fields(schema, items, flag):
                problems.append(err)
    return problems


# -- the check ---------------------------------------------------------------------------------------------------
def check(commands: list[DocCommand]) -> tuple[dict, list[str]]:
    """Parse every command; returns ``(counts, failures)``."""
    from collections import Counter

    counts: Counter = Counter()
    failures: list[str] = []
    for c in commands:
        counts[f"commands ({c.source})"] += 1
        if not c.argv:
            counts["skipped: `intermash` alone (no subcommand)"] += 1
            continue
        kinds = set()
        for var in variants(c.argv):
            counts["variants"] += 1
            argv0 = [t for t, _ in var]
            bad = unknown_options(argv0)
            if bad:
                failures.append(
                    f"{c.where()}: unknown option(s) {', '.join(bad)} for `intermash {' '.join(argv0)}`"
                )
                continue
            ns, err, argv = parse(var)
            partial = "..." in argv0
            if err is not None:
                if "the following arguments are required" in err and (partial or c.source == "inline"):
                    kinds.add("partial" if partial else "mention")
                    continue
                if "expected one argument" in err and partial:
                    kinds.add("partial")
                    continue
                failures.append(f"{c.where()}: `intermash {' '.join(argv)}`: {err}")
                continue
            kinds.add("placeholders filled" if any(is_ph for _, is_ph in var) else "parsed as written")
            _, path, _ = leaf(parser(), argv)
            for p in config_problems(path, ns, {t for t, is_ph in var if is_ph}, counts):
                failures.append(f"{c.where()}: {p}")
        order = ["parsed as written", "placeholders filled", "mention", "partial"]
        if kinds:  # each command counted once, by its least complete variant
            counts[f"commands {max(kinds, key=order.index)}"] += 1
    return dict(counts), failures


@lru_cache(maxsize=1)
def doc_commands() -> Extracted:
    out = Extracted([], [], [])
    for f in doc_files():
        got = extract(f)
        out.commands.extend(got.commands)
        out.errors.extend(got.errors)
        out.skipped.extend(got.skipped)
    return out


def test_every_doc_command_line_parses():
    docs = doc_commands()
    assert not docs.errors, "doc lines that are not shell:\n" + "\n".join(docs.errors)
    counts, failures = check(docs.commands)
    counts["skipped: intermash not in command position"] = len(docs.skipped)
    print("\n".join(f"{k}: {v}" for k, v in sorted(counts.items())))
    print("\n".join(f"skipped: {x}" for x in docs.skipped))
    skipped = "\n".join(docs.skipped)
    assert not docs.skipped, (
        f"commands that mention intermash but do not start with it (not parsed):\n{skipped}"
    )
    assert not failures, f"{len(failures)} doc command line(s) do not parse:\n" + "\n".join(failures)
    assert counts.get("commands (fence)", 0) >= 80 and counts.get("commands (inline)", 0) >= 60, counts
    assert counts.get("train presets checked", 0) >= 3, counts


def test_the_check_reads_doc_notation_and_catches_a_wrong_option(tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text(
        "Run `intermash eval GRASPS --protocol dro|geometric [--workers N] --out DIR` or `intermash plugins`.\n"
        "\n"
        "```bash\n"
        "OUT=runs/x\n"
        "intermash data synth --hand allegro --objects primitives \\\n"
        "    --per-object 4 --out $OUT   # a comment --no-such-flag\n"
        "MASTER_PORT=1 intermash train cpu data=[tokens/a] max_steps=5\n"
        "intermash experiment ... --tokens t\n"
        "intermash hand add my.urdf --nam mine\n"
        "intermash train cpu no_such_key=1\n"
        "intermash train no_such_preset\n"
        "intermash sample --ckpt c --hand h --out o --ik no_such_ik_key=1\n"
        "```\n"
        "\n"
        "```python\n"
        "intermash train  # not shell: ignored\n"
        "```\n"
    )
    got = extract(doc, root=tmp_path)
    assert not got.errors and not got.skipped
    commands = got.commands
    by_line = {(c.line, c.source): c for c in commands}
    want = "data synth --hand allegro --objects primitives --per-object 4 --out runs/x".split()
    assert [c.argv for c in commands if c.line == 5] == [want]  # joined, comment dropped, $OUT expanded
    assert by_line[(7, "fence")].argv[:2] == ["train", "cpu"]
    assert len(commands) == 2 + 7  # the python block is not read
    counts, failures = check(commands)
    assert counts["variants"] == 2 + 1 + 7  # dro|geometric: two variants
    text = "\n".join(failures)
    assert len(failures) == 4, text
    assert "doc.md:9 " in text and "--nam" in text  # an abbreviation is not the option's name
    assert "doc.md:10 " in text and "no_such_key" in text
    assert "doc.md:11 " in text and "no_such_preset" in text
    assert "doc.md:12 " in text and "no_such_ik_key" in text


@pytest.mark.parametrize(
    "argv", [["plugins", "--jsn"], ["hand", "ad", "x"], ["experiment", "no-such-design"]]
)
def test_a_wrong_option_subcommand_or_choice_fails(argv):
    counts, failures = check([DocCommand("doc.md", 1, "fence", " ".join(argv), argv)])
    assert len(failures) == 1, (counts, failures)
