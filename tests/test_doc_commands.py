"""Every command line that README.md and docs/*.md quote is one its command accepts. Each is read from a fenced
block (lines ending in ``\\`` joined; also ``# = caher-...`` comments, which name the command a make target
runs) or from an inline span that starts with the command's name, and parsed by the command's own parser and
checks, nothing run: no training, no store, no demo set. A quote with a placeholder in it is in SKIP, with why.
Make targets and their variables are tests/test_front_page.py's."""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from caher.options import wants_help

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
COMMANDS = ("caher-train", "caher-sweep", "caher-report", "caher-demos", "caher-tune")
PLACEHOLDERS = ("<", "...", "…")  # a quote holding one of these must be in SKIP

# (file, the command as quoted, its comment left out): why it is not parsed. Kept small: a quote is here only
# where it cannot be run as written; an entry the docs no longer quote fails test_every_command_is_quoted_...
SKIP = {
    ("README.md", "caher-report build --from reports/results/verdicts --out <folder>"): "placeholder <folder>",
    ("README.md", "caher-sweep <experiment> profile=... jobs=... launcher=..."): "a usage template",
    ("README.md", "caher-sweep <experiment> profile=<profile> dry_run=true probe=false"): "a usage template",
    ("README.md", "caher-sweep table1 defs_dir=<folder>"): "placeholder <folder>",
    ("docs/portability.md", "caher-sweep ... precision=bf16"): "a usage template",
    ("docs/presets.md", "caher-sweep her_workers defs_dir=experiments/presets_screen profile=her_workers "
                        "launcher=slurm jobs=3 slurm_time_min=180 runs_dir=/shared/caher/runs "
                        "tracking_uri=http://<tracking-host>:5000 slurm_partition=<partition>"):
        "placeholders <tracking-host>, <partition>",
    ("docs/presets.md", "caher-report curves --from ... --at 10,20,30,40,50 --window 5"): "placeholder ...",
    ("docs/presets.md", "caher-sweep table1 defs_dir=experiments/presets_screen profile=<name> only=gail"):
        "placeholder <name>",
    ("docs/reports.md", "caher-report build --from runs.csv [more.csv | folder ...]"): "a usage template",
    ("docs/reports.md", "caher-report compare mine.csv [more.csv | folder ...] --with reports/results/verdicts "
                        "[--out reports/out/compare]"): "a usage template",
    ("docs/robustness.md", "caher-train resume=..."): "placeholder ...",
    ("docs/robustness.md", "caher-tune trials=20 storage=postgresql://caher:<password>@127.0.0.1:5433/optuna "
                           "tracking_uri=http://127.0.0.1:5050"): "placeholder <password>",
    ("docs/robustness.md", "MLFLOW_TRACKING_USERNAME=admin MLFLOW_TRACKING_PASSWORD=... caher-train "
                           "mlflow.tracking_uri=http://<host>:5050"): "placeholders ..., <host>",
    ("docs/robustness.md", "caher-train resume=<run dir>"): "placeholder <run dir>",
    ("docs/runs.md", "caher-train resume=<run dir>"): "placeholder <run dir>",
    ("docs/sweeps.md", "caher-sweep <experiments> profile=verdicts dry_run=true probe=false"): "a usage template",
    ("docs/sweeps.md", "caher-report export --profile verdicts --experiment <grid>"): "placeholder <grid>",
    ("docs/sweeps.md", "caher-report export --profile P --experiment <grid> -o reports/results/P/<grid>/runs.csv"):
        "placeholders P (the section's profile), <grid>",
    ("docs/sweeps.md", "caher-sweep all profile=P committed=reports/results/P"): "placeholder P, the section's profile",
    ("docs/sweeps.md", "caher-report export --experiment <grid>"): "placeholder <grid>",
    ("docs/sweeps.md", "caher-report export --profile paper --experiment $g --tracking-uri http://<login-node>:5050 "
                       "-o reports/results/paper/$g/runs.csv"): "placeholder <login-node> (and $g, a loop's grid)",
    # The folders these name are made by the doc's steps just above them (tests/test_own_method.py runs "mine").
    ("docs/usage.md", "PYTHONPATH=mine caher-train 'hydra.searchpath=[file://'$PWD'/mine]' algo=td3_her_noisy "
                      "task=push"): "needs mine/, the folder of one's own method that the doc makes",
    ("docs/usage.md", "caher-sweep table1 defs_dir=mine profile=smoke"): "needs mine/, the folder the doc makes",
    ("docs/sweeps.md", "caher-sweep demos profile=verdicts defs_dir=part committed=reports/results/verdicts"):
        "needs part/, the folder the line above it makes",
}


@dataclass(frozen=True)
class Quote:
    file: str  # relative to the checkout
    line: int
    text: str  # as written, its shell comment left out
    words: tuple[str, ...]  # the command's name, then its arguments as the shell passes them
    inline: bool

    @property
    def name(self) -> str:
        return self.words[0]

    @property
    def where(self) -> str:
        return f"{self.file}:{self.line}"


def _command(text: str, file: str, line: int, inline: bool) -> Quote | None:
    """The quote of ``text`` if it is a command line of one of COMMANDS (after leading ``$ `` and ``VAR=value``
    words, the name possibly with a folder, e.g. .venv/bin/caher-train)."""
    text = re.sub(r"(^|\s)#(\s.*)?$", "", text.strip().removeprefix("$ ")).strip()  # a shell comment
    try:
        words = shlex.split(text)
    except ValueError:  # unbalanced quotes: no command line
        return None
    while words and re.match(r"[A-Z_][A-Z0-9_]*=", words[0]):
        words.pop(0)
    if not words or os.path.basename(words[0]) not in COMMANDS:
        return None
    return Quote(file, line, text, (os.path.basename(words[0]), *words[1:]), inline)


def quotes(path: Path) -> list[Quote]:
    """Every command line ``path`` quotes, in order."""
    rel = str(path.relative_to(ROOT))
    lines = path.read_text().splitlines()
    out: list[Quote] = []
    prose: list[tuple[int, str]] = []  # (line number, text) outside fenced blocks
    fence, i = False, 0
    while i < len(lines):
        line = lines[i]
        if line.lstrip().startswith(("```", "~~~")):
            fence = not fence
        elif fence:
            start, text = i + 1, line
            while text.rstrip().endswith("\\") and i + 1 < len(lines):
                i += 1
                text = text.rstrip()[:-1].rstrip() + " " + lines[i].strip()
            q = _command(text, rel, start, inline=False)
            if q:
                out.append(q)
            said = re.search(r"\s#\s*=\s*(caher-\S.*)$", text)  # make report ...  # = caher-report build ...
            if said:
                q = _command(said.group(1), rel, start, inline=False)
                if q:
                    out.append(q)
        else:
            prose.append((i + 1, line))
        i += 1
    # Inline spans, paired within a paragraph (a span may wrap onto its next line, never over a blank one).
    paragraphs: list[list[tuple[int, str]]] = [[]]
    for n, t in prose:
        if t.strip():
            paragraphs[-1].append((n, t))
        elif paragraphs[-1]:
            paragraphs.append([])
    for para in paragraphs:
        text = "\n".join(t for _, t in para)
        for m in re.finditer(r"`([^`]+)`", text):
            if m.group(1).strip().startswith(COMMANDS):
                q = _command(" ".join(m.group(1).split()), rel, para[text.count("\n", 0, m.start())][0], inline=True)
                if q:
                    out.append(q)
    return out


def subcommands(name: str) -> set[str]:
    """The words a command takes in its first place besides options (caher-sweep: decide; its experiments are
    the command line itself)."""
    if name == "caher-report":
        from reports.cli import parser

        return set(next(a for a in parser()._actions if a.dest == "cmd").choices)
    if name == "caher-demos":
        from caher.demos.cli import COMMANDS as DEMO_COMMANDS

        return {c for c in DEMO_COMMANDS if c}
    return {"decide"} if name == "caher-sweep" else set()


def is_mention(q: Quote) -> bool:
    """An inline span naming a command or one of its subcommands alone (`caher-train`, `caher-report export`):
    the name, not a command line. A subcommand that no longer exists is no mention and fails as a command."""
    return q.inline and (len(q.words) == 1 or len(q.words) == 2 and q.words[1] in subcommands(q.name))


ALL = [q for f in DOCS for q in quotes(f)]
CHECKED = [q for q in ALL if not is_mention(q)]


def _param(q: Quote):
    why = SKIP.get((q.file, q.text))
    marks = [pytest.mark.skip(reason=f"{q.where}: {why}")] if why else []
    return pytest.param(q, id=f"{q.where} {q.text}", marks=marks)


# ---- each command's parser ------------------------------------------------------------------------------------

def check_train(args: list[str]) -> None:
    """caher-train: the config composed from the overrides and its values checked (experiments/train.py
    ``precheck``, less what needs this machine or the run dir: hardware, a resume's saved config, the store)."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from caher.validate import compose_error, validate
    from experiments.train import compose

    assert not any(a.startswith("-") for a in args), f"Hydra's own flags are not checked here: {args}"
    try:
        cfg = compose(args)
    except (HydraException, OmegaConfBaseException) as e:
        raise ValueError(compose_error(e)) from None
    validate(cfg)


class Planned(Exception):
    """run_sweep got past every check of its options (experiments/sweep.py), to where it reads this machine."""


def check_sweep(args: list[str], monkeypatch) -> None:
    """caher-sweep: experiments/commands.py's dispatch, then experiments/sweep.py ``run_sweep``'s checks of the
    options, profile and ``only=``, with its plan a run per method (composing a real one takes 10 s a command
    here) and stopped before the bf16 check (this CPU's), the committed CSVs, the probe and the plan's print;
    experiments/decide.py ``parse`` and its profile for ``caher-sweep decide``."""
    from experiments import decide, launch, plan, sweep

    # parse() points plan.HERE at a defs_dir and puts it on sys.path and PYTHONPATH: undone after the test
    monkeypatch.setattr(plan, "HERE", plan.HERE)
    monkeypatch.setattr(sys, "path", list(sys.path))
    if "PYTHONPATH" in os.environ:
        monkeypatch.setenv("PYTHONPATH", os.environ["PYTHONPATH"])
    else:
        monkeypatch.delenv("PYTHONPATH", raising=False)
    if args[:1] == ["decide"]:
        o = decide.parse(args[1:])
        plan.load_yaml("profile", o["profile"])
        return
    if wants_help(args):
        assert "usage: caher-sweep" in sweep.usage()
        return

    def one_run_per_method(experiments, profile, runs_dir, data_dir=None):
        return [plan.Run(cell=f"{e}/{m}", seed=0, overrides=[], epochs=1, algo=m)
                for e in experiments for m in plan.load_yaml("experiment", e)["methods"]]

    def stop(*_, **__):
        raise Planned

    def never(*_, **__):
        raise AssertionError("run_sweep went on past its checks")

    import torch

    monkeypatch.setattr(plan, "plan_runs", one_run_per_method)
    monkeypatch.setattr(sweep, "check_precision", stop)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)  # device=cuda: the docs' machine may have one
    for mod, attr in ((launch, "init_store"), (launch, "build_demo_sets"), (launch, "launch"),
                      (plan, "mark_committed"), (sweep.estimate, "print_plan")):
        monkeypatch.setattr(mod, attr, never)
    with pytest.raises(Planned):
        sweep.run_sweep(args)


def check_report(args: list[str]) -> None:
    """caher-report: its argparse parser (reports/cli.py ``parser``); ``--help`` passes."""
    from reports.cli import parser

    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            parser().parse_args(args)
    except SystemExit as e:
        if e.code not in (0, None):
            raise ValueError(err.getvalue().strip().splitlines()[-1]) from None


def check_demos(args: list[str], tmp_path: Path) -> None:
    """caher-demos: caher/demos/cli.py ``parse`` (every value checked); a ``path=`` that is not here is a file."""
    from caher.demos.cli import parse

    if wants_help(args):
        return
    stand_in = tmp_path / "demos.npz"
    stand_in.write_bytes(b"")
    parse([f"path={stand_in}" if a.startswith("path=") and not Path(a[5:]).exists() else a for a in args])


def check_tune(args: list[str]) -> None:
    """caher-tune: experiments/tune.py ``parse``, then the trials' config composed and checked as ``tune`` does
    before it opens the study's storage."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from caher.validate import compose_error, validate
    from experiments.train import compose
    from experiments.tune import SHORT, parse

    if wants_help(args):
        return
    o, overrides = parse(args)
    try:
        validate(compose([f"algo={o['algo']}", f"task={o['task']}", *SHORT, *overrides]))
    except (HydraException, OmegaConfBaseException) as e:
        raise ValueError(compose_error(e)) from None


# ---- the tests --------------------------------------------------------------------------------------------------

@pytest.mark.fast
@pytest.mark.parametrize("q", [_param(q) for q in CHECKED])
def test_a_quoted_command_line_parses(q: Quote, monkeypatch, tmp_path):
    assert not any(p in q.text for p in PLACEHOLDERS), (
        f"{q.where}: {q.text!r} holds a placeholder: write a command that runs, or add it to SKIP with why")
    monkeypatch.chdir(ROOT)  # relative paths (defs_dir=experiments/presets_screen) as from the checkout
    args = list(q.words[1:])
    refused = None
    try:
        if q.name == "caher-train":
            check_train(args)
        elif q.name == "caher-sweep":
            check_sweep(args, monkeypatch)
        elif q.name == "caher-report":
            check_report(args)
        elif q.name == "caher-demos":
            check_demos(args, tmp_path)
        else:
            check_tune(args)
    except ValueError as e:  # every command's bad input: caher.options.OptionError, validate's ValueError
        refused = f"{type(e).__name__}: {e}"
    if refused:
        pytest.fail(f"{q.where}: {q.text}\n  {refused}", pytrace=False)


BROKEN = [  # doc commands with one thing wrong, each refused where the command itself would refuse it
    "caher-train algo=td3_cahr task=push",  # no such preset
    "caher-train algo=td3_caher task=push train.epoch=3",  # no such key
    "caher-train algo=td3_caher train.epochs=0",  # a value validate() refuses
    "caher-sweep tabel1 profile=quick",
    "caher-sweep table1 profile=quik",
    "caher-sweep table1 profil=quick",
    "caher-sweep table1 profile=quick dry_run=ture",
    "caher-sweep table1 profile=quick jobs=two",
    "caher-sweep table1 profile=quick launcher=slurrm",
    "caher-sweep table1 profile=quick only=td3_cahr",  # checked against the grid's methods, after the plan
    "caher-sweep screen profile=screen",  # an experiment of defs_dir=experiments/presets_screen, not given
    "caher-sweep decide max_seeds=20 budget_h=12",  # no committed=
    "caher-sweep decide committed=x profile=quik",
    "caher-report build --profle quick",  # (--profil would pass: argparse takes a prefix of an option)
    "caher-report exprt --profile quick -o runs.csv",
    "caher-report export --profile quick",  # -o is required
    "caher-demos task=push qualty=high",
    "caher-demos export-minari count=2001",
    "caher-tune trials=N",
    "caher-tune task=push train.epoch=3",
]


@pytest.mark.fast
@pytest.mark.parametrize("text", BROKEN)
def test_a_broken_command_fails(text, monkeypatch, tmp_path):
    words = shlex.split(text)
    with pytest.raises(pytest.fail.Exception, match=re.escape(text)):
        test_a_quoted_command_line_parses(Quote("x.md", 1, text, tuple(words), False), monkeypatch, tmp_path)


@pytest.mark.fast
def test_every_command_is_quoted_somewhere_and_every_skip_is_still_quoted():
    names = {q.name for q in CHECKED}
    assert names == set(COMMANDS), sorted(set(COMMANDS) - names)
    quoted = {(q.file, q.text) for q in CHECKED}
    assert set(SKIP) <= quoted, sorted(set(SKIP) - quoted)


@pytest.mark.fast
def test_the_extraction_finds_fenced_joined_inline_and_said_commands(tmp_path, monkeypatch):
    doc = tmp_path / "docs" / "x.md"
    doc.parent.mkdir()
    doc.write_text("Run `caher-sweep table1 profile=quick` or `caher-train`, not `make test`.\n\n"
                   "```\n$ caher-train algo=td3_her \\\n    task=push   # a comment\n"
                   "make report PROFILE=quick   # = caher-report build --profile quick\n"
                   "echo caher-tune\n```\nA span `caher-report export\n--profile quick -o x.csv` that wraps.\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    got = [(q.line, q.words, q.inline) for q in quotes(doc)]
    assert got == [(4, ("caher-train", "algo=td3_her", "task=push"), False),
                   (6, ("caher-report", "build", "--profile", "quick"), False),
                   (1, ("caher-sweep", "table1", "profile=quick"), True),
                   (1, ("caher-train",), True),
                   (9, ("caher-report", "export", "--profile", "quick", "-o", "x.csv"), True)]
    assert [is_mention(q) for q in quotes(doc)] == [False, False, False, True, False]
