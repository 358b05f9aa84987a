"""What identifies a run, and what its run dir holds: the one place every part of caher reads them from.

* :class:`Cell` — a run's grid cell as a record, which with the seed names the run: its MLflow run name and tags
  (:mod:`caher.tracking`), the tidy table's cell columns (reports.gather) and its run dir under a sweep
  (``<runs_dir>/<profile>/<cell>/s<seed>``, experiments/plan.py). ``str(cell)`` is its key and
  :meth:`Cell.parse` reads one back; :func:`check_axes` refuses a grid axis that the record does not hold;
* :data:`VOLATILE` — keys that do not identify a run: a sweep compares a run's saved config with the one its
  grid asks for without them (:func:`comparable`), and :func:`config_digest` fingerprints what is left, so that
  a run exported to a tidy CSV can be matched to a grid's run on another machine;
* :data:`RESUMABLE` — keys a resumed run may change (``caher-train resume=``, :func:`caher.validate.check_resume`);
  every one of them is also in :data:`VOLATILE`, so that a run resumed with one of them is still the same run;
* :data:`LEGACY_DEFAULTS` — keys added after runs were saved without them, set to how those runs behaved;
* :data:`UNDIGESTED_AT` — keys added after runs were digested without them, left out of the digest at that value;
* the names of an epoch's readings of success between its cycles (``train.evals_per_epoch`` > 1): the
  trainer's MLflow metrics and the tidy table's columns (:func:`reading_metric`, :func:`reading_column`);
* the run dir's file names (``*_FILE``) and :data:`DEFAULT_TRACKING_URI`, the MLflow store of every command
  that is given none (``caher-train``, ``caher-sweep``, ``caher-tune``, ``caher-report``; the Makefile's
  ``make mlflow-ui`` repeats it, since make cannot import it).

Plain data and pure functions, no imports of torch or MLflow: the reports read it too.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import re
import typing
from dataclasses import dataclass
from pathlib import Path

# -- the MLflow store ---------------------------------------------------------------------------------------
DEFAULT_TRACKING_URI = "sqlite:///mlruns.db"  # relative: caher-train anchors it to the folder it starts in

# -- a run dir's files (caher.trainer writes them; caher-sweep and resume read them) ------------------------
CONFIG_FILE = "config.yaml"  # the run's full config, as trained: what resume continues and a sweep compares
STATUS_FILE = "status.json"  # how far it got (status, epoch, MLflow run id): a sweep skips, resumes or restarts by it
CHECKPOINT_FILE = "checkpoint.pt"  # caher.checkpoint: the state resume starts from, after every checkpoint_every epochs
POLICY_FILE = "policy.pt"  # caher.policy: the actor and normalisers alone, for evaluation and rendering
EVAL_FILE = "eval_last.npz"  # the last evaluation's states (in MLflow as eval/epoch_<n>.npz, Figures 14-15)
JOB_FILE = "job.json"  # in each seed dir of a K-seed job (caher.trainer): the job's run dir and seeds
LOG_FILE = "train.log"  # Hydra's job log (``<hydra.job.name>.log``, the run dir being Hydra's output dir)
SPOOL_DIR = "mlflow-spool"  # what the MLflow store did not take yet (caher.tracking.Spool)
HYDRA_DIR = ".hydra"  # Hydra's config copy, written by a new run (a resumed run keeps its start's)
# caher.checkpoint's files beside a checkpoint: the one kept before it, and the checksum of each
PREV_SUFFIX = ".prev"
CHECKSUM_SUFFIX = ".sha256"
# Any one of these in a folder marks it as a caher-train run dir, which a sweep may delete for a fresh start.
RUN_FILES = (STATUS_FILE, CONFIG_FILE, CHECKPOINT_FILE, JOB_FILE, LOG_FILE)

# -- which config keys identify a run -----------------------------------------------------------------------
# Keys a resumed run may change; everything else comes from the run's saved config.
RESUMABLE = ("train.epochs", "train.progress", "train.torch_threads", "train.vector_env", "device")
# Keys whose value may differ between the saved and the wanted config of the same run without it being another
# run: where it runs, how it is logged, and how far it goes (train.epochs: a run with fewer epochs than the
# profile asks is resumed to reach them; train.seeds_per_process: a seed stacked with others gives its curve
# alone, bit for bit at fp32, docs/stacked.md). Every RESUMABLE key is one (a resume must not make another run).
VOLATILE = ("run_dir", "resume", "extend_from", "device", "mlflow", "sweep", "train.progress", "train.torch_threads",
            "train.vector_env", "train.epochs", "train.seeds_per_process", "demos.data_dir", "demos.path")
# Keys added after runs were saved without them, with the value that matches how those runs
# behaved (the new default differs), so that resuming an older run does not change its method.
LEGACY_DEFAULTS = {"caher.fit_demos": True}
# Keys added after runs were digested without them, left out of :func:`comparable` at the value every run had
# before (so those runs' digests, committed in CSVs, stay theirs); another value makes another run.
UNDIGESTED_AT = {"train.evals_per_epoch": 1}

# -- an epoch's readings between its cycles (train.evals_per_epoch > 1) -------------------------------------
# Reading i of an epoch is logged with the epoch as eval/mid<i>/success_rate and eval/mid<i>/env_steps
# (caher.trainer); the tidy table (reports.gather) holds them as success_mid<i> and env_steps_mid<i>, which
# reports.stats reads. Metric leaf -> column stem, success first:
READINGS = {"success_rate": "success", "env_steps": "env_steps"}
_READING_METRIC = re.compile(r"eval/mid(\d+)/(%s)" % "|".join(READINGS))
_READING_COLUMN = re.compile(r"(%s)_mid(\d+)" % "|".join(READINGS.values()))


def reading_metric(part: int, leaf: str) -> str:
    """The MLflow metric of reading ``part`` of an epoch: ``leaf`` is a key of :data:`READINGS`."""
    assert leaf in READINGS, leaf
    return f"eval/mid{part}/{leaf}"


def reading_column(part: int, stem: str) -> str:
    """The tidy table's column of reading ``part``: ``stem`` is a value of :data:`READINGS`."""
    assert stem in READINGS.values(), stem
    return f"{stem}_mid{part}"


def column_of_reading_metric(metric: str) -> str | None:
    """The tidy table's column for an MLflow metric of a reading, or None for any other metric."""
    m = _READING_METRIC.fullmatch(metric)
    return None if m is None else reading_column(int(m[1]), READINGS[m[2]])


def reading_columns(columns) -> list[str]:
    """The readings' columns among ``columns``, by reading, success before env steps."""
    order = list(READINGS.values())
    found = [(int(m[2]), order.index(m[1]), c) for c in columns if (m := _READING_COLUMN.fullmatch(str(c)))]
    return [c for *_, c in sorted(found)]


def reading_parts(columns) -> list[int]:
    """The readings (``i`` of ``success_mid<i>``) among ``columns``, in order."""
    return sorted({int(m[2]) for c in columns if (m := _READING_COLUMN.fullmatch(str(c))) and m[1] == "success"})


def fmt_number(x: float) -> str:
    """1.0 -> '1', 0.5 -> '0.5': numbers in cell keys read as written in the presets."""
    return f"{float(x):g}"


# -- a run's grid cell --------------------------------------------------------------------------------------
CELL_TAG = "caher.cell"  # the MLflow tag of a run's cell key; each axis has its own too, caher.<column>
TAG_PREFIX = "caher."
# Config keys a grid may vary without being part of the cell: the seed names a run within its cell.
NON_CELL_AXES = ("seed",)
NO_DEMOS = "none"  # the quality of a cell without demos


class CellError(ValueError):
    """A cell key that is not as :class:`Cell` writes it, or a grid axis that is not one of its fields: one line."""


@dataclass(frozen=True)
class Axis:
    """How one field of :class:`Cell` is named outside it: the grid's config key, the tidy column and MLflow tag,
    and its part of the key."""

    config: str  # the config key a grid sets it by (a Hydra override): demos.count, or a group choice: algo, task
    column: str  # its column in the tidy table (reports.gather); its MLflow tag is caher.<column>
    prefix: str = ""  # its part of the key is this and its value as text: n2000
    read: str = ""  # where a composed Config holds it, where not at ``config`` (task: task.name)
    no_demos: object = None  # a demo axis: its value in a cell without demos (so ddpg's cells ignore a grid's demos)
    # An axis added after runs were keyed without it: the value those runs had. At that value its part is left out
    # of the key, so that they keep their names and run dirs (and its config key belongs in UNDIGESTED_AT, at the
    # same value, so that they keep their digests); it needs a prefix and comes after the axes without one.
    unkeyed_at: object = None


def axis(config: str, column: str, prefix: str = "", **kw):
    """A field of :class:`Cell` (or of a record that extends it) with its :class:`Axis`."""
    a = Axis(config, column, prefix, **kw)
    extra = {} if a.unkeyed_at is None else {"default": a.unkeyed_at}
    return dataclasses.field(metadata={"axis": a}, **extra)


_KIND = {int: "a whole number", float: "a number", str: "text"}


def _text(v) -> str:
    return fmt_number(v) if isinstance(v, float) else str(v)


def _plain(v):
    """A value as a grid's YAML writes it: 1.0 -> 1, so that its override reads as the key's ``l1``."""
    v = getattr(v, "value", v)  # an Enum (caher.config.Quality)
    return int(v) if isinstance(v, float) and v.is_integer() else v


@dataclass(frozen=True)
class Cell:
    """A run's grid cell: the settings a sweep's grid varies, which with the seed name a run (its MLflow run name and
    tags, caher.tracking; its run dir under a sweep). One serializer, ``str(cell)`` (``td3_caher/push/high/n2000/r1:1/l1``),
    and one parser, :meth:`parse`; everything else reads the fields. A run without demos has quality ``none``,
    count 0 and ratio ``-``, so ``ddpg`` and ``ddpg_her`` cells are the same whatever demo set a grid names.

    Each field's :class:`Axis` says how the rest of caher names it, so that a field added here (or in a record that
    extends this one) reaches the key, the tags, the tidy table's columns and :func:`check_axes` without more code."""

    algo: str = axis("algo", "algo")  # cfg.algo: the preset's method name
    task: str = axis("task", "task", read="task.name")
    quality: str = axis("demos.quality", "demo_quality", no_demos=NO_DEMOS)
    n: int = axis("demos.count", "demo_count", "n", no_demos=0)
    ratio: str = axis("demos.ratio", "ratio", "r", no_demos="-")  # demo:agent transitions per batch
    lam: float = axis("actor.action_l2", "action_l2", "l")  # the actor's action loss weight (λ)

    def __post_init__(self):
        types = _types(type(self))
        for name in _axes(type(self)):
            v, typ = getattr(self, name), types[name]
            try:
                v = _plain(v) if typ is not str else str(getattr(v, "value", v))
                if typ is int and (isinstance(v, bool) or int(v) != v):
                    raise ValueError
                v = typ(v) if typ is not float else float(fmt_number(v))  # λ as the key writes it (0.3, not 0.1 + 0.2)
            except (TypeError, ValueError):
                raise CellError(f"{name}={getattr(self, name)!r} is not {_KIND[typ]}") from None
            if typ is str and (not v or "/" in v):
                raise CellError(f"{name}={v!r}: an axis's text is not empty and holds no '/'")
            object.__setattr__(self, name, v)
        if not self.has_demos:
            demo = {n: a.no_demos for n, a in _axes(type(self)).items() if a.no_demos is not None and n != "quality"}
            off = [f"{n}={getattr(self, n)!r}" for n, v in demo.items() if getattr(self, n) != v]
            if off:
                keep = ", ".join(f"{n}={v!r}" for n, v in demo.items())
                raise CellError(f"a cell without demos (quality {NO_DEMOS!r}) has {keep}, not {', '.join(off)}")

    @property
    def has_demos(self) -> bool:
        return self.quality != NO_DEMOS

    # -- the key: one serializer, one parser ------------------------------------------------------------------
    def __str__(self) -> str:
        return "/".join(a.prefix + _text(getattr(self, name)) for name, a in _axes(type(self)).items()
                        if a.unkeyed_at is None or getattr(self, name) != a.unkeyed_at)

    @property
    def key(self) -> str:
        return str(self)

    @classmethod
    def parse(cls, key: str) -> "Cell":
        """The cell of a key as :meth:`__str__` writes it; :class:`CellError` (one line) for any other string, also
        one that names the same cell otherwise (``l1.0``), since two names of one cell would be two cells to a report."""
        axes, types = _axes(cls), _types(cls)
        fixed = [n for n, a in axes.items() if a.unkeyed_at is None]
        form = "/".join(axes[n].prefix + f"<{n}>" for n in fixed)
        parts = str(key).split("/")
        if len(parts) < len(fixed):
            raise CellError(f"cell key {key!r}: {len(parts)} parts, a cell key has {len(fixed)} ({form})")
        vals, rest = {}, parts[len(fixed):]
        for name in axes:
            a = axes[name]
            if name in fixed:
                part = parts[fixed.index(name)]
            elif rest and rest[0].startswith(a.prefix):
                part = rest.pop(0)
            else:
                continue  # at its unkeyed_at default
            if not part.startswith(a.prefix):
                raise CellError(f"cell key {key!r}: {part!r} should begin with {a.prefix!r} ({form})")
            text = part[len(a.prefix):]
            try:
                vals[name] = types[name](text)
            except ValueError:
                raise CellError(f"cell key {key!r}: {name} {text!r} is not {_KIND[types[name]]} ({form})") from None
        if rest:
            raise CellError(f"cell key {key!r}: {len(parts)} parts, a cell key has {len(fixed)} ({form})")
        try:
            cell = cls(**vals)
        except CellError as e:
            raise CellError(f"cell key {key!r}: {e}") from None
        if str(cell) != key:
            raise CellError(f"cell key {key!r} is not as caher writes it: {str(cell)!r}")
        return cell

    # -- from a config, to tags, columns and overrides -------------------------------------------------------
    @classmethod
    def of(cls, cfg) -> "Cell":
        """The cell of a :class:`caher.config.Config`."""
        d = cfg.demos
        has_demos = bool(d.path) or d.count > 0
        vals = {}
        for name, a in _axes(cls).items():
            if a.no_demos is not None and not has_demos:
                vals[name] = a.no_demos
            else:
                vals[name] = functools.reduce(getattr, (a.read or a.config).split("."), cfg)
        return cls(**vals)

    @classmethod
    def column_types(cls) -> dict[str, str]:
        """The tidy table's column of each axis and its type (reports.gather.RUN_COLUMNS): a whole number as
        int64, anything else as its text in the key (λ = 0.5 reads as written)."""
        types = _types(cls)
        return {a.column: "int64" if types[n] is int else "str" for n, a in _axes(cls).items()}

    @classmethod
    def tag_columns(cls) -> dict[str, str]:
        """MLflow tag -> tidy column: the key's and each axis's (caher.tracking.run_tags writes them)."""
        return {CELL_TAG: "cell", **{TAG_PREFIX + a.column: a.column for a in _axes(cls).values()}}

    @classmethod
    def unkeyed_columns(cls) -> dict[str, str]:
        """The columns of the axes added later, with the value a run before them had (its tag and column lacking)."""
        return {a.column: _text(a.unkeyed_at) for a in _axes(cls).values() if a.unkeyed_at is not None}

    def columns(self) -> dict[str, str]:
        """Tidy column -> value as text (the key's part without its prefix)."""
        return {a.column: _text(getattr(self, n)) for n, a in _axes(type(self)).items()}

    def tags(self) -> dict[str, str]:
        """The run's MLflow tags of its cell: ``caher.cell`` and one per axis (README, "Runs in MLflow")."""
        return {CELL_TAG: str(self), **{TAG_PREFIX + c: v for c, v in self.columns().items()}}

    def settings(self) -> dict[str, object]:
        """Config key -> value that make this cell (a grid's ``methods``, ``tasks`` and ``axes``): a cell without
        demos sets no demo axis."""
        return {a.config: _plain(getattr(self, n)) for n, a in _axes(type(self)).items()
                if self.has_demos or a.no_demos is None}

    def overrides(self) -> list[str]:
        """:meth:`settings` as Hydra overrides, quoted where a ``:`` or ``,`` would split the value."""
        out = []
        for k, v in self.settings().items():
            s = str(v)
            out.append(f"{k}='{s}'" if any(c in s for c in ":,") else f"{k}={s}")
        return out


@functools.lru_cache(maxsize=None)
def _axes(cls) -> dict[str, Axis]:
    """Field name -> Axis of a cell record, in key order; checks what :meth:`Cell.parse` relies on."""
    out = {f.name: f.metadata["axis"] for f in dataclasses.fields(cls) if "axis" in f.metadata}
    later = [n for n, a in out.items() if a.unkeyed_at is not None]
    names = list(out)
    if later and names[-len(later):] != later:
        raise TypeError(f"{cls.__qualname__}: axes with unkeyed_at ({', '.join(later)}) come after the others")
    prefixes = [out[n].prefix for n in later]
    if any(not p for p in prefixes) or any(p != q and q.startswith(p) for p in prefixes for q in prefixes):
        raise TypeError(f"{cls.__qualname__}: axes with unkeyed_at need prefixes that do not begin one another")
    return out


@functools.lru_cache(maxsize=None)
def _types(cls) -> dict[str, type]:
    hints = typing.get_type_hints(cls)
    return {n: hints[n] for n in _axes(cls)}


def cell_key(cfg) -> str:
    """The run's grid cell key: ``str(Cell.of(cfg))``."""
    return str(Cell.of(cfg))


def check_axes(axes, record: type[Cell] = Cell, grid: str = "") -> None:
    """Raise :class:`CellError` naming the first of ``axes`` that is not part of ``record``: a grid that varies a
    setting its cell does not hold would give two runs one cell name and run dir, and merge them in every table.
    ``axes``: config keys (``algo``, ``task``, ``demos.count``) or Hydra overrides (``demos.count=200``);
    :data:`NON_CELL_AXES` and Hydra's own ``hydra.*`` settings pass. ``grid``: named in the error."""
    fields = _axes(record)
    known = {k for a in fields.values() for k in (a.config, a.read) if k} | set(NON_CELL_AXES)
    for item in axes:
        key = str(item).split("=", 1)[0].lstrip("+~")
        if key in known or key.startswith("hydra."):
            continue
        raise CellError(f"{f'{grid}: ' if grid else ''}grid axis {key!r} is not part of a run's cell "
                        f"({', '.join(a.config for a in fields.values())}; or {', '.join(NON_CELL_AXES)}): its settings "
                        f"would share one cell name and run dir; vary it through presets (algo=...) or make it a field "
                        f"of {record.__module__}.{record.__qualname__}")


def comparable(cfg) -> dict:
    """``cfg`` (a :class:`caher.config.Config`) as a plain dict without its :data:`VOLATILE` keys: two configs of
    the same run compare equal."""
    from omegaconf import OmegaConf

    d = OmegaConf.to_container(OmegaConf.structured(cfg), resolve=False, enum_to_str=True)
    for key in VOLATILE:
        node, *rest = key.split(".")
        if rest:
            d.get(node, {}).pop(rest[0], None)
        else:
            d.pop(node, None)
    for key, value in UNDIGESTED_AT.items():
        node, leaf = key.split(".")
        if d.get(node, {}).get(leaf, value) == value:
            d.get(node, {}).pop(leaf, None)
    return d


def config_digest(cfg) -> str:
    """A 16-hex-digit fingerprint of :func:`comparable` ``(cfg)``: equal for two configs of the same run, on any
    machine (paths, device and logging are VOLATILE). The trainer tags each run with it (``caher.config_digest``,
    the tidy CSV's ``config_digest``), and ``caher-sweep committed=`` counts a committed run as done by it."""
    text = json.dumps(comparable(cfg), sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def prev_file(path: str | Path) -> Path:
    """The file :mod:`caher.checkpoint` keeps before the latest ``path``."""
    path = Path(path)
    return path.with_name(path.name + PREV_SUFFIX)


def resumable(run_dir: str | Path) -> bool:
    """A checkpoint to resume from: the latest, or the one kept before it, which caher-train falls back to when
    the latest is cut off or corrupt (caher.checkpoint.load)."""
    ck = Path(run_dir) / CHECKPOINT_FILE
    return ck.is_file() or prev_file(ck).is_file()
