"""Registries of between-trial blocks, stage procedures and report figures.

Study modules (``orchestrator/studies/<study>.py``) register their own with
the decorators below; every module in :mod:`orchestrator.studies` is imported
by :func:`lookup` the first time a scenario names something not registered
yet, and a scenario may name further modules under ``modules:``.

Block interface
---------------
A block is a class registered with :func:`register_block`. The campaign
constructs it once per campaign as ``cls(settings: dict, context: BlockContext)``
and after every trial calls ``update(result: TrialResult, state: CampaignState)
-> BlockOutput``. Blocks run in scenario order: estimators first (they may
add derived signals to ``result.signals`` and return ``metric=None``), then
the learning block, which returns the metric of the trial just run and the
command tables of the next trial (``BlockOutput.tables``: source name ->
table of shape (n_rows, n_columns), columns in the source's port order, per
member). Optional class attributes ``settings_keys`` (a dict key -> doc)
and ``required_settings`` (names) let the scenario check reject unknown and
missing settings before anything runs. Optional methods
``get_state() -> dict`` / ``set_state(dict)`` (numpy arrays, numbers) make a
block with memory beyond the command resumable; without them the campaign
reconstructs the block by replaying nothing: only the tables are restored.

Stage interface
---------------
A stage procedure is a function registered with :func:`register_stage`:
``fn(ctx: StageContext) -> dict``. It may build systems and run trials
through ``ctx``, write files into ``ctx.rundir.path``, and return outputs
(JSON-able values and numpy arrays) kept for later stages in
``ctx.outputs[stage_name]``; an output ``"tables"`` (source name -> table)
is what ``tables_from:`` of a later stage takes.

What a stage reads of the others makes the study's stage graph
(:mod:`orchestrator.campaigns.stage_graph`): ``register_stage(name,
reads={"reference_from": "nominal"})`` declares the settings that name the
stages it reads (with the stage each defaults to, or None); a stage so
declared sees in ``ctx.outputs`` only the stages it depends on. A stage
registered without ``reads`` (or with ``report=True``) depends on every
earlier stage, so it never runs beside them.

Figure interface
----------------
``@register_figure("name")`` on ``fn(run_dir: Path, summary: dict, out_dir: Path)
-> list[Path]``; ``cosim report`` calls every figure named in the scenario's
``report: {figures: [...]}`` besides the default ones.

>>> @register_block("doc_example_block")
... class Noop:
...     settings_keys = {"gain": "unused"}
...     def __init__(self, settings, context): pass
...     def update(self, result, state): return BlockOutput(metric=0.0)
>>> "doc_example_block" in BLOCKS
True
"""
from __future__ import annotations

import importlib
import pkgutil
from dataclasses import dataclass, field

import numpy as np

BLOCKS: dict[str, type] = {}
STAGES: dict[str, object] = {}
FIGURES: dict[str, object] = {}
#: stage kinds that write the study's report from the other stages (cosim report reruns them)
REPORT_STAGES: set[str] = set()
#: stage kind -> the settings naming the stages it reads -> their default stage (or None);
#: a kind not listed here depends on every earlier stage
STAGE_READS: dict[str, dict[str, str | None]] = {}
#: stage kind -> function(StageSpec) -> names of the stage's independent parts (see
#: :func:`register_stage`)
STAGE_PARTS: dict[str, object] = {}
#: modules of orchestrator.studies that failed to import: name -> error text
IMPORT_ERRORS: dict[str, str] = {}
_discovered = False


@dataclass
class BlockOutput:
    """What a block returns after a trial.

    Attributes
    ----------
    tables : dict of str to ndarray
        Source name -> table for the next trial (rows at the source's rate).
    metric : float or None
        The trial's scalar error metric (the learning block gives it).
    stop : str or None
        A stop reason the block decides by itself ("converged", "failed", ...).
    info : dict
        Extra per-trial values written into summary.json's trial entry.
    signals : dict of str to ndarray or orchestrator.running.trial.DerivedSignal
        Signals derived from the trial (an estimate, the ILC update), SI, to
        store with it (:meth:`orchestrator.running.trial.TrialResult.add_signal`). A
        plain (n,) or (n, n_members) array takes the time base of the
        recorder with n rows and unit ``"1"``; a ``DerivedSignal(data, unit,
        time=None, recorder=None, members=None)`` gives its SI unit, either
        its own sample times ``time`` (s) or the ``recorder`` whose times it
        shares, and the member names of a 2-D ``data``. In the trial file:
        ``/signals/<name>`` with attributes ``unit``, ``recorder``,
        ``members`` (JSON) and ``derived = True``; own times as
        ``/time/derived:<name>`` (the ``recorder`` attribute then reads
        ``derived:<name>``). The name must not be a recorded signal's.
    metric_unit : str or None
        SI unit of ``metric`` (None: not given, printed without a unit).
    """

    tables: dict[str, np.ndarray] = field(default_factory=dict)
    metric: float | None = None
    stop: str | None = None
    info: dict = field(default_factory=dict)
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    #: SI unit of ``metric`` ("rad", "m", "%"); summary.json ``metric_unit``, the
    #: progress line ``error 32.4 mrad``
    metric_unit: str | None = None


def register_block(name: str):
    """Class decorator: register a between-trial block under ``name``."""
    def deco(cls):
        BLOCKS[name] = cls
        cls.block_name = name
        return cls
    return deco


def register_stage(name: str, *, report: bool = False, reads: dict | None = None,
                   parts=None):
    """Function decorator: register a stage procedure under ``name``.

    ``report=True``: it only reads the other stages' run directories and
    writes the study's report (``STUDY/report.md``); ``cosim report STUDY``
    runs it again (:mod:`orchestrator.report`).
    ``reads``: setting key -> default stage name (or None), the settings that
    name the earlier stages whose outputs it reads besides ``tables_from``
    (keys ending in ``_from`` in nested settings, such as a block's
    ``models_from``, are found without being listed); None: it may read any
    earlier stage.
    ``parts``: function(StageSpec) -> list of names of pieces of the stage that
    do not depend on each other (the laws of ``compare_laws``). A concurrent
    study runs each piece as a node of its own (``ctx.part`` is its name: the
    procedure runs that piece alone and returns its result, picklable) and then
    the stage once more with ``ctx.part_results`` (name -> result) to join
    them; a sequential study runs the stage once, ``ctx.part`` None, and the
    procedure runs every piece itself (:mod:`orchestrator.sweeps.stages`).
    """
    def deco(fn):
        STAGES[name] = fn
        if parts is not None:
            STAGE_PARTS[name] = parts
        if report:
            REPORT_STAGES.add(name)
        if reads is not None and not report:
            STAGE_READS[name] = dict(reads)
        return fn
    return deco


def register_figure(name: str):
    """Function decorator: register a report figure under ``name``."""
    def deco(fn):
        FIGURES[name] = fn
        return fn
    return deco


def import_module(name: str):
    return importlib.import_module(name)


def discover(studies: bool = False) -> None:
    """Import the built-in blocks; with ``studies``, every module of orchestrator.studies.

    Study modules pull in scipy/control/pymunk (seconds to import), so they
    are imported only when a name is not registered yet (:func:`lookup`).
    """
    global _discovered
    importlib.import_module("orchestrator.campaigns.blocks")
    if not studies or _discovered:
        return
    _discovered = True
    try:
        pkg = importlib.import_module("orchestrator.studies")
    except ImportError:
        return
    for info in pkgutil.iter_modules(pkg.__path__):
        name = f"orchestrator.studies.{info.name}"
        try:
            importlib.import_module(name)
        except Exception as e:  # noqa: BLE001 - one broken study must not hide the others
            IMPORT_ERRORS[name] = f"{type(e).__name__}: {e}"


def lookup(table: dict, name: str):
    """``table[name]``, importing the study modules first if it is not registered."""
    discover()
    if name not in table:
        discover(studies=True)
    return table.get(name)


def import_errors_text() -> str:
    if not IMPORT_ERRORS:
        return ""
    return " (study modules that failed to import: " + "; ".join(
        f"{k}: {v}" for k, v in IMPORT_ERRORS.items()) + ")"
