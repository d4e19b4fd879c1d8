"""Every parking method on the same seeded episodes of every scene: tables and plots.

    python -m agents.benchmark --out out/benchmark                 # default, < 30 min
    python -m agents.benchmark --quick --out out/benchmark_quick   # a few episodes, < 3 min
    python -m agents.benchmark --episodes 100 --scenes parking,bay --methods scvx_rs,bc \\
        --out out/bench_small

Scenes (:data:`agents.benchmark.scenes.SCENES`): highway-env's ``parking-v0`` with its
walls, the same with 10 parked cars, and park_env's paper reverse and parallel scenes and
the realistic bay and kerb-side parallel gap. Methods
(:data:`agents.benchmark.methods.METHODS`): the SCvx expert from the straight-line and
from the Reeds–Shepp initialisation, the Reeds–Shepp path tracked with obstacles ignored,
the SB3 baseline (``--sb3``, trained on ``parking-v0`` and run as it is on every scene)
and behaviour cloning (``--bc``: one run folder per scene).

Episode ``i`` of every scene is ``env.reset(seed=S + i)`` for every method, and run by
:func:`agents.evaluation.rollout.run_episode`: the experts drive until parked (strict test), learned
policies until the env's own success termination (they never say they are done), so
strict parking is the expert's measure and success the env's. Per scene and method the
table gives success (the env's ``is_success``), strict parking, crash rate (success and
crashes with their 95 % Wilson intervals, :func:`~agents.evaluation.summary.rate_interval`),
mean path length, cusps and time to success of the successful episodes, mean time to park of the
parked ones, compute time of the policy per env step (planning included) and the env
steps (and expert episodes) of training used.

Writes into ``--out``: ``episodes.csv`` (one row per episode, appended as episodes
finish), ``results.csv`` and ``results.md`` (rewritten as each scene-method pair
finishes), ``traces.json`` (rear-axle paths of the first ``--traces`` episodes with their
scenes) and, at the end, the plots of :mod:`agents.benchmark.plots`. Interrupted
(Ctrl-C), it keeps every finished episode and writes the tables and plots of what is
done; ``--resume`` continues a run, skipping the episodes already in ``episodes.csv``.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import logging
import math
import multiprocessing as mp
import os
import sys
import time
from collections import defaultdict
from collections.abc import Generator, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from tqdm import tqdm

from agents.benchmark.methods import (
    METHOD_BY_NAME,
    METHOD_NAMES,
    ModelPaths,
    training_record,
)
from agents.benchmark.scenes import SCENE_BY_NAME, SCENES, Scene
from agents.common.cli import add_logging_flags, command_parser, parse_command_line
from agents.common.envs import rollout_config
from agents.common.extras import MissingExtraError, require
from agents.common.observations import Observation, policy_observation
from agents.common.processes import results_as_completed
from agents.common.provenance import csv_text, write_text_atomic
from agents.evaluation.rollout import EpisodeResult, episode_from_record, run_episode
from agents.evaluation.summary import summarise
from agents.expert.adapters import make_adapter
from agents.policies.factory import model_path
from park_env.checks import check_count

log = logging.getLogger(__name__)

BASELINES = Path(__file__).resolve().parents[2] / "benchmarks" / "baselines"
DEFAULT_SB3 = BASELINES / "tqc_parking-v0"
DEFAULT_BC = BASELINES / "bc"
DEFAULT_BC_LIDAR = BASELINES / "bc_lidar"
DEFAULT_SB3_LIDAR = BASELINES / "sb3_lidar"
DEFAULT_DAGGER = BASELINES / "dagger"
DEFAULT_DAGGER_VOTE = BASELINES / "dagger_vote"
DEFAULT_EPISODES = 50
QUICK_EPISODES = 2
CHUNK_EPISODES = 25  # episodes per worker task (one policy, planner build, model load each)


SUMMARY_COLUMNS = (
    "scene", "method", "episodes", "success_rate", "parked_rate", "crash_rate",
    "success_low", "success_high", "crash_low", "crash_high", "path_length_m", "cusps",
    "time_to_success_s", "time_to_park_s", "policy_ms_per_step",
    "train_env_steps", "expert_episodes", "expert_labels", "note",
)
EPISODE_FIELDS = tuple(f.name for f in fields(EpisodeResult))
EPISODE_COLUMNS = ("scene", "method", *EPISODE_FIELDS)
#: Columns of ``episodes.csv`` added since its first version, with the value that the
#: rows of an earlier file get (:func:`read_episodes`).
ADDED_COLUMNS: dict[str, str] = {"episode_return": "nan"}


class BenchmarkError(RuntimeError):
    """The benchmark cannot start or a worker failed (the message says which)."""


@dataclass(frozen=True)
class Task:
    """Episodes of one scene and method, run in one worker with one policy."""

    scene: Scene
    method: str
    model: str | None
    seeds: tuple[int, ...]
    traced: tuple[int, ...]  # seeds whose paths are recorded


@dataclass(frozen=True)
class TaskResult:
    task: Task
    episodes: tuple[EpisodeResult, ...]
    traces: dict[int, dict[str, Any]]  # seed -> {"path": [[x, y, heading]...], "scenario"}


def run_task(task: Task) -> TaskResult:
    """Run a task's episodes (in a worker process or here)."""
    method = METHOD_BY_NAME[task.method]
    observation = policy_observation(task.model) if task.model else Observation()
    env = observation.make_env(task.scene.env_id,
                               rollout_config(task.scene.env_id, task.scene.config,
                                              method.learned))
    try:
        env.reset(seed=task.seeds[0])  # highway-env builds its road on reset
        policy = method.make_policy(env, Path(task.model) if task.model else None)
        adapter = make_adapter(env)
        results: list[EpisodeResult] = []
        traces: dict[int, dict[str, Any]] = {}
        for seed in task.seeds:
            trace: list[tuple[float, float, float]] | None = None
            scenario = None
            if seed in task.traced:
                env.reset(seed=seed)
                scenario = adapter.scenario().to_dict()
                trace = []
            results.append(run_episode(env, policy, seed, stop_at_success=method.learned,
                                       adapter=adapter, trace=trace))
            if trace is not None:
                traces[seed] = {"path": [[round(v, 4) for v in p] for p in trace],
                                "scenario": scenario}
    finally:
        env.close()
    return TaskResult(task, tuple(results), traces)


def _init_worker(learned: bool) -> None:
    """Worker start: a worker that runs learned policies gives torch one core."""
    if learned:
        import torch  # the rl extra: learned policies run on torch

        torch.set_num_threads(1)  # one core per worker


def check_requirements(settings: BenchmarkSettings) -> None:
    """Refuse, before any output or worker, methods whose packages are not installed.

    Raises:
        MissingExtraError: a learned method is selected and the ``rl`` extra is missing
            (the message names the methods and how to run without them).
    """
    learned = [m for m in settings.methods if METHOD_BY_NAME[m].learned]
    if not learned:
        return
    experts = [m for m in settings.methods if not METHOD_BY_NAME[m].learned] or [
        m for m in METHOD_NAMES if not METHOD_BY_NAME[m].learned]
    methods = f"method{'s' if len(learned) > 1 else ''} {', '.join(learned)}"
    require(f"agents.benchmark ({methods})", "torch", "stable_baselines3",
            *(("sb3_contrib",) if {"sb3", "sb3_lidar"} & set(learned) else ()),
            hint=f"or run without them: --methods {','.join(experts)}")


# --------------------------------------------------------------------------- tables
def summarise_cell(scene: Scene, method: str, episodes: Sequence[dict[str, Any]],
                   model: Path | None) -> dict[str, Any]:
    """One table row from the episode rows of a scene and method: the
    :func:`~agents.evaluation.summary.summarise` of the episodes (path length, cusps and
    time to success over the successful ones) and the model's training record."""
    summary = summarise([episode_from_record(e) for e in episodes])
    row: dict[str, Any] = {
        "scene": scene.name, "method": method, "episodes": summary.episodes,
        "success_rate": summary.success_rate, "parked_rate": summary.parked_rate,
        "crash_rate": summary.crash_rate,
        "success_low": summary.success_interval[0], "success_high": summary.success_interval[1],
        "crash_low": summary.crash_interval[0], "crash_high": summary.crash_interval[1],
        "path_length_m": summary.mean_success_path_length_m,
        "cusps": summary.mean_success_cusps,
        "time_to_success_s": summary.mean_time_to_success_s,
        "time_to_park_s": summary.mean_time_to_park_s,
        "policy_ms_per_step": summary.policy_ms_per_step,
        "train_env_steps": 0, "expert_episodes": 0, "expert_labels": 0, "note": "",
    }
    if model is not None:
        record = training_record(model)
        row["train_env_steps"] = record.env_steps
        row["expert_episodes"] = record.expert_episodes
        row["expert_labels"] = record.expert_labels
        if record.trained_on and record.trained_on != scene.env_id:
            row["note"] = f"trained on {record.trained_on}"
    return row


def _cell(row: dict[str, Any], key: str, kind: str) -> str:
    """One table cell; a rate (``kind="rate"``) with its 95 % interval: ``99 % (95–100)``."""
    if kind == "label":
        return METHOD_BY_NAME[row["method"]].label
    if kind == "rate" and row["episodes"]:
        name = key.removesuffix("_rate")
        return (f"{_fmt(row[key], 'pct')} ({100 * row[f'{name}_low']:.0f}–"
                f"{100 * row[f'{name}_high']:.0f})")
    return _fmt(row[key], "pct" if kind == "rate" else kind)


def _fmt(value: Any, kind: str) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return "–"
    if kind == "pct":
        return f"{100 * value:.0f} %"
    if kind == "int":
        return f"{int(value):,}"
    if kind == "f1":
        return f"{value:.1f}"
    if kind == "f2":
        return f"{value:.2f}"
    return str(value)


MARKDOWN_COLUMNS = (  # (key, header, format)
    ("method", "method", "label"), ("episodes", "episodes", "int"),
    ("success_rate", "success (95 % interval)", "rate"),
    ("parked_rate", "strict parking", "pct"), ("crash_rate", "crash (95 % interval)", "rate"),
    ("path_length_m", "path length (m)", "f1"),
    ("cusps", "cusps", "f1"), ("time_to_success_s", "time to success (s)", "f1"),
    ("time_to_park_s", "time to park (s)", "f1"),
    ("policy_ms_per_step", "compute per step (ms)", "f2"),
    ("train_env_steps", "training env steps", "int"),
    ("expert_episodes", "expert episodes", "int"),
    ("expert_labels", "expert labels", "int"), ("note", "note", "str"),
)


def markdown_table(rows: Sequence[dict[str, Any]]) -> str:
    """The results as Markdown: one table per scene, methods in registry order."""
    parts: list[str] = []
    for scene in SCENES:
        mine = sorted((r for r in rows if r["scene"] == scene.name),
                      key=lambda r: METHOD_NAMES.index(r["method"]))
        if not mine:
            continue
        parts.append(f"**{scene.label}** (`{scene.env_id}`"
                     + (f", `{json.dumps(scene.config)}`" if scene.config else "") + ")\n")
        parts.append("| " + " | ".join(h for _, h, _ in MARKDOWN_COLUMNS) + " |")
        parts.append("|" + "|".join("---" for _ in MARKDOWN_COLUMNS) + "|")
        for r in mine:
            cells = [_cell(r, key, kind) for key, _, kind in MARKDOWN_COLUMNS]
            parts.append("| " + " | ".join(cells) + " |")
        parts.append("")
    return "\n".join(parts)


# --------------------------------------------------------------------------- output files
class Output:
    """The files of one benchmark run; every write keeps what was there."""

    def __init__(self, out: Path, resume: bool, overwrite: bool) -> None:
        self.out = out
        self.episodes_csv = out / "episodes.csv"
        self.traces_json = out / "traces.json"
        if self.episodes_csv.exists() and not (resume or overwrite):
            raise BenchmarkError(f"{out} already holds a benchmark (episodes.csv); pass "
                                 "--resume to continue it or --overwrite to replace it")
        out.mkdir(parents=True, exist_ok=True)
        if overwrite and not resume:
            for p in (self.episodes_csv, self.traces_json):
                p.unlink(missing_ok=True)
        self.episodes: list[dict[str, Any]] = []
        self.traces: dict[str, Any] = {}
        if self.episodes_csv.exists():
            self.episodes = read_episodes(self.episodes_csv)
        else:
            write_text_atomic(self.episodes_csv, csv_text([EPISODE_COLUMNS]))
        if self.traces_json.exists():
            self.traces = json.loads(self.traces_json.read_text())

    def done(self, scene: str, method: str) -> set[int]:
        return {int(e["seed"]) for e in self.episodes
                if e["scene"] == scene and e["method"] == method}

    def add(self, result: TaskResult) -> None:
        rows = [{"scene": result.task.scene.name, "method": result.task.method, **asdict(e)}
                for e in result.episodes]
        with self.episodes_csv.open("a", newline="") as f:  # whole rows, on disk now
            f.write(csv_text([[row[k] for k in EPISODE_COLUMNS] for row in rows]))
            f.flush()
            os.fsync(f.fileno())
        self.episodes += rows
        if result.traces:
            key = f"{result.task.scene.name}/{result.task.method}"
            self.traces.setdefault(key, {}).update({str(s): t for s, t in result.traces.items()})
            write_text_atomic(self.traces_json, json.dumps(self.traces))

    def write_tables(self, rows: Sequence[dict[str, Any]], header: str) -> None:
        write_text_atomic(self.out / "results.csv", csv_text(
            [SUMMARY_COLUMNS, *([row[k] for k in SUMMARY_COLUMNS] for row in rows)]))
        write_text_atomic(self.out / "results.md", header + "\n\n" + markdown_table(rows))


def read_episodes(path: Path) -> list[dict[str, Any]]:
    """The episode rows of an ``episodes.csv``.

    A torn last row (a run killed while writing it: no line end, or too few fields) is
    dropped with a warning, and the file rewritten without it, so that its episode runs
    again and later rows start on a line of their own; a torn header is written again. A
    file of an earlier version, without the columns of :data:`ADDED_COLUMNS`, is
    rewritten in this version's columns, its rows given those columns' old values.

    Raises:
        BenchmarkError: the file is not an episodes.csv of this or an earlier version, or
            a row before the last is malformed.
    """
    with path.open(newline="") as f:
        text = f.read()
    records = list(csv.reader(io.StringIO(text)))
    torn = bool(text) and not text.endswith("\n")
    header, rows = (records[0], records[1:]) if records else ([], [])
    columns = list(EPISODE_COLUMNS)
    if not rows and header != columns and (torn or not header):  # killed while writing it
        header, torn = columns, True
    earlier = header == [c for c in columns if c not in ADDED_COLUMNS]
    if header != columns and not earlier:
        raise BenchmarkError(f"{path} is not an episodes.csv of this version (columns "
                             f"{header[:4]}...); pass --overwrite to start again")
    if rows and (torn or len(rows[-1]) != len(header)):
        log.warning("%s: dropped its torn last row (a run was stopped while writing it): "
                    "%.60r; that episode runs again", path, text.splitlines()[-1])
        rows = rows[:-1]
        torn = True
    for line, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise BenchmarkError(f"{path}: row {line} has {len(row)} fields, not "
                                 f"{len(header)}; pass --overwrite to start again")
    if earlier:
        log.warning("%s: written by an earlier version; rewritten with the columns added "
                    "since (%s) at their old values", path, ", ".join(ADDED_COLUMNS))
        rows = [[dict(zip(header, row, strict=True)).get(c, ADDED_COLUMNS.get(c))
                 for c in columns] for row in rows]
    if torn or earlier:
        write_text_atomic(path, csv_text([columns, *rows]))
    return [_parse_episode(dict(zip(columns, row, strict=True))) for row in rows]


_BOOL = {"True": True, "False": False}


def _parse_episode(raw: dict[str, str]) -> dict[str, Any]:
    row: dict[str, Any] = {}
    for key, value in raw.items():
        if value in _BOOL:
            row[key] = _BOOL[value]
        else:
            try:
                row[key] = int(value)
            except ValueError:
                try:
                    row[key] = float(value)
                except ValueError:
                    row[key] = value
    return row


# --------------------------------------------------------------------------- the run
@dataclass(frozen=True)
class BenchmarkSettings:
    """What to run (see the module doc)."""

    out: Path
    episodes: int = DEFAULT_EPISODES
    seed: int = 2000
    scenes: tuple[str, ...] = tuple(s.name for s in SCENES)
    methods: tuple[str, ...] = METHOD_NAMES
    all_pairs: bool = False  # also the scene-method pairs a Scene skips by default
    sb3: Path = DEFAULT_SB3
    bc: Path = DEFAULT_BC
    bc_lidar: Path = DEFAULT_BC_LIDAR
    dagger: Path = DEFAULT_DAGGER
    sb3_lidar: Path = DEFAULT_SB3_LIDAR
    dagger_vote: Path = DEFAULT_DAGGER_VOTE
    workers: int = 2
    traces: int = 3
    resume: bool = False
    overwrite: bool = False
    plots: bool = True
    progress: bool = True

    def __post_init__(self) -> None:
        check_count(self, ("episodes", "workers"))
        check_count(self, ("traces",), minimum=0)
        unknown = [s for s in self.scenes if s not in SCENE_BY_NAME]
        if unknown:
            raise ValueError(f"unknown scene(s) {', '.join(unknown)}; choose from "
                             f"{', '.join(SCENE_BY_NAME)}")
        unknown = [m for m in self.methods if m not in METHOD_BY_NAME]
        if unknown:
            raise ValueError(f"unknown method(s) {', '.join(unknown)}; choose from "
                             f"{', '.join(METHOD_NAMES)}")

    @property
    def models(self) -> ModelPaths:
        """Where the learned methods' models are."""
        return ModelPaths(self.sb3, self.bc, self.bc_lidar, self.dagger, self.sb3_lidar,
                          self.dagger_vote)


def plan_tasks(settings: BenchmarkSettings, output: Output) -> list[Task]:
    """The tasks still to run, longest first (highway-env scenes, then the experts)."""
    seeds = range(settings.seed, settings.seed + settings.episodes)
    traced = tuple(seeds[:settings.traces])
    tasks: list[Task] = []
    for name in settings.scenes:
        scene = SCENE_BY_NAME[name]
        for method in settings.methods:
            if method in scene.skipped and not settings.all_pairs:
                continue
            model = METHOD_BY_NAME[method].model_for(scene, settings.models)
            if model is not None:
                model = model_path(model)  # FileNotFoundError names it
                training_record(model)
            todo = [s for s in seeds if s not in output.done(name, method)]
            for i in range(0, len(todo), CHUNK_EPISODES):
                chunk = tuple(todo[i:i + CHUNK_EPISODES])
                tasks.append(Task(scene, method, str(model) if model else None, chunk,
                                  tuple(s for s in chunk if s in traced)))
    tasks.sort(key=lambda t: (not t.scene.env_id.startswith("parking"),
                              -METHOD_BY_NAME[t.method].weight))
    return tasks


def _rows(settings: BenchmarkSettings, output: Output) -> list[dict[str, Any]]:
    cells: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for e in output.episodes:  # one pass, rather than one per scene and method
        if settings.seed <= int(e["seed"]) < settings.seed + settings.episodes:
            cells[(e["scene"], e["method"])].append(e)
    rows = []
    for name in settings.scenes:
        scene = SCENE_BY_NAME[name]
        for method in settings.methods:
            mine = cells.get((name, method))
            if mine:
                model = METHOD_BY_NAME[method].model_for(scene, settings.models)
                rows.append(summarise_cell(scene, method, mine, model))
                if method in scene.skipped and not settings.all_pairs:
                    rows[-1]["note"] = f"{len(mine)} episodes from an earlier run; " \
                        + scene.skipped[method]
            elif method in scene.skipped:
                rows.append({**{k: math.nan for k in SUMMARY_COLUMNS}, "scene": name,
                             "method": method, "episodes": 0, "train_env_steps": 0,
                             "expert_episodes": 0, "expert_labels": 0,
                             "note": scene.skipped[method]})
    return rows


def _header(settings: BenchmarkSettings, wall_s: float, complete: bool) -> str:
    state = "complete" if complete else "INCOMPLETE (interrupted; finished episodes only)"
    return (f"Benchmark: {settings.episodes} episodes per scene (seeds {settings.seed}–"
            f"{settings.seed + settings.episodes - 1}), {state}, {wall_s:.0f} s wall time "
            f"with {settings.workers} worker(s)"
            + (" in this resumed invocation (earlier episodes ran before)." if settings.resume
               else "."))


def _method_runs(settings: BenchmarkSettings, method: str) -> dict[str, Path] | None:
    """The run folder of a learned ``method`` ("dagger", "bc_lidar") per scene, or
    ``None`` when the method is not benchmarked."""
    if method not in settings.methods:
        return None
    return {name: getattr(settings, method) / SCENE_BY_NAME[name].learned_folder
            for name in settings.scenes}


def run_benchmark(settings: BenchmarkSettings) -> list[dict[str, Any]]:
    """Run (or resume) the benchmark; returns the table rows. See the module doc.

    Raises:
        BenchmarkError: the output folder holds a run (without resume / overwrite), or a
            worker failed.
        FileNotFoundError: a learned method's model is missing (the message names it).
        MissingExtraError: a learned method is selected without the ``rl`` extra.
        KeyboardInterrupt: after writing what was finished.
    """
    check_requirements(settings)
    output = Output(settings.out, settings.resume, settings.overwrite)
    tasks = plan_tasks(settings, output)
    t0 = time.perf_counter()
    bar = tqdm(total=sum(len(t.seeds) for t in tasks), desc="benchmark", unit="ep",
               disable=not settings.progress, file=sys.stderr)
    complete = False
    results = _results(tasks, settings.workers)
    try:
        for result in results:
            output.add(result)
            bar.update(len(result.episodes))
            bar.set_postfix_str(f"{result.task.scene.name}/{result.task.method}")
            output.write_tables(_rows(settings, output),
                                _header(settings, time.perf_counter() - t0, False))
        complete = True
    finally:
        results.close()  # stops the worker processes now, even when interrupted mid-write
        bar.close()
        rows = _rows(settings, output)
        output.write_tables(rows, _header(settings, time.perf_counter() - t0, complete))
        if settings.plots and rows and output.episodes:  # nothing to draw without episodes
            from agents.benchmark.plots import write_plots  # matplotlib: only for plots

            try:
                write_plots(settings.out, rows, output.episodes, output.traces,
                            settings.sb3 if "sb3" in settings.methods else None,
                            _method_runs(settings, "dagger"),
                            _method_runs(settings, "bc_lidar"))
            except Exception:  # noqa: BLE001 - plots must not lose the tables
                log.exception("could not draw the plots")
    return rows


def _results(tasks: Sequence[Task], workers: int) -> Generator[TaskResult, None, None]:
    """Task results as they finish: here (one worker) or in spawned processes, each with
    torch on one core when learned policies run (their compute per step is one core's)."""
    learned = any(METHOD_BY_NAME[t.method].learned for t in tasks)
    if workers == 1 or len(tasks) <= 1:
        _init_worker(learned)
        return (run_task(task) for task in tasks)
    return results_as_completed(run_task, tasks, workers, BenchmarkError, _init_worker,
                                (learned,))


def main(argv: Sequence[str] | None = None) -> int:
    parser = command_parser("agents.benchmark", __doc__)
    parser.add_argument("--out", type=Path, required=True, default=argparse.SUPPRESS,
                        help="output folder")
    parser.add_argument("--episodes", type=int,
                        help=f"episodes per scene and method (None: {DEFAULT_EPISODES}; "
                             f"with --quick: {QUICK_EPISODES})")
    parser.add_argument("--seed", type=int, default=BenchmarkSettings.seed,
                        help="episode i uses seed S + i")
    parser.add_argument("--quick", action="store_true",
                        help=f"{QUICK_EPISODES} episodes per scene and method (CI)")
    parser.add_argument("--scenes", default=",".join(SCENE_BY_NAME),
                        help="comma-separated subset of the scenes")
    parser.add_argument("--methods",
                        help=f"comma-separated subset of {','.join(METHOD_NAMES)}; given, "
                             "every named method runs on every scene (None: all, without "
                             "the pairs a scene leaves out)")
    parser.add_argument("--sb3", type=Path, default=DEFAULT_SB3,
                        help="SB3 baseline: model zip or agents.train_rl run folder")
    parser.add_argument("--bc", type=Path, default=DEFAULT_BC,
                        help="folder of agents.train_bc runs, one per scene name "
                             "(parking serves both parking-v0 scenes)")
    parser.add_argument("--bc-lidar", type=Path, default=DEFAULT_BC_LIDAR,
                        help="folder of BC runs with the lidar observation, one per scene")
    parser.add_argument("--dagger", type=Path, default=DEFAULT_DAGGER,
                        help="folder of agents.dagger runs, one per scene")
    parser.add_argument("--sb3-lidar", type=Path, default=DEFAULT_SB3_LIDAR,
                        help="folder of agents.train_rl runs with the lidar observation, one "
                             "per scene")
    parser.add_argument("--dagger-vote", type=Path, default=DEFAULT_DAGGER_VOTE,
                        help="folder of ensembles of DAgger fits (agents ensemble), one per "
                             "scene")
    parser.add_argument("--workers", type=int,
                        default=min(BenchmarkSettings.workers, mp.cpu_count()),
                        help="worker processes (1: none, episodes run in this process)")
    parser.add_argument("--traces", type=int, default=BenchmarkSettings.traces,
                        help="episodes per scene whose paths are plotted")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out (skip finished episodes)")
    parser.add_argument("--overwrite", action="store_true", help="replace the run in --out")
    parser.add_argument("--no-plots", action="store_true", help="write the tables only")
    add_logging_flags(parser, "ERROR")
    args = parse_command_line(parser, argv)
    if logging.getLogger().getEffectiveLevel() > logging.WARNING:
        # the benchmark's own warnings are about the user's files (a torn row dropped):
        # shown even at the default level, which quiets the libraries' warnings
        logging.getLogger("agents.benchmark").setLevel(logging.WARNING)
    episodes = args.episodes or (QUICK_EPISODES if args.quick else DEFAULT_EPISODES)
    try:
        settings = BenchmarkSettings(
            out=args.out, episodes=episodes, seed=args.seed,
            scenes=tuple(args.scenes.split(",")),
            methods=tuple(args.methods.split(",")) if args.methods else METHOD_NAMES,
            all_pairs=bool(args.methods),
            sb3=args.sb3, bc=args.bc, bc_lidar=args.bc_lidar, dagger=args.dagger,
            sb3_lidar=args.sb3_lidar, dagger_vote=args.dagger_vote,
            workers=args.workers, traces=args.traces,
            resume=args.resume, overwrite=args.overwrite, plots=not args.no_plots,
            progress=not args.quiet)
    except ValueError as error:
        parser.error(str(error))
    t0 = time.perf_counter()
    try:
        rows = run_benchmark(settings)
    except (BenchmarkError, FileNotFoundError, MissingExtraError) as error:
        parser.error(str(error))
    except KeyboardInterrupt:
        print(f"interrupted: finished episodes kept in {args.out}", file=sys.stderr)
        return 130
    print(markdown_table(rows))
    print(f"wrote {args.out}/results.md, results.csv, episodes.csv and plots "
          f"in {time.perf_counter() - t0:.0f} s")
    return 0
