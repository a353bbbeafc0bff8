"""A campaign on a Dask cluster: scenes as tasks, results streamed back, resumable.

:func:`run_campaign` opens the campaign directory (escort.campaign.store), then

1. generates the scenes it does not hold yet (each a task: escort.campaign.generator),
2. runs the scenes without a result (each a task: escort.campaign.worker.run_scene),
   writing each record as it arrives, under a progress bar (done, failed, collisions so
   far, ETA),
3. reruns a few failures of every failure class and the worst scenes that did not fail
   (:func:`kept_runs`, at most ``max_kept_runs``) to keep their run directories (the
   simulation is deterministic, so they are the same runs; every other scene reproduces
   from its file),
4. writes the tables and the page (escort.campaign.page).

Every record carries the digest of the code that ran it (escort.provenance), and
campaign.json the digest of the last run; resuming with other code warns, and the page
counts the records of each version.

Executors: an embedded ``distributed.LocalCluster`` with one single-threaded worker process
per core (``workers`` to choose), an existing cluster (``scheduler`` = its address, e.g.
``tcp://host:8786``), or ``serial`` (this process, no Dask: for references and debugging).
A scene that raises, diverges or times out is a record; Ctrl-C stops the campaign with
every finished record kept, and the next run resumes.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from escort import __version__
from escort.campaign.envelope import Envelope
from escort.campaign.generator import GeneratedScene, generate_scene, scene_stem
from escort.campaign.spec import Campaign
from escort.campaign.store import CampaignStore
from escort.campaign.worker import SceneTask, run_scene
from escort.errors import EscortError
from escort.provenance import source_digest

if TYPE_CHECKING:
    from distributed import Client

__all__ = ["CampaignRun", "Executor", "executor", "kept_runs", "run_campaign"]

#: Environment of the worker processes: numpy's BLAS single-threaded, one scene per core.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@dataclass
class CampaignRun:
    """What :func:`run_campaign` did: scenes generated and run now, and the page written."""

    generated: int
    ran: int
    kept: int
    page: Path


Item = TypeVar("Item")
Out = TypeVar("Out")


class Executor(Protocol):
    """Where a campaign's tasks run."""

    def map_unordered(
        self, fn: Callable[[Item], Out], items: Iterable[Item]
    ) -> Iterator[tuple[Item, Out | BaseException]]:
        """``(item, fn(item))`` for every item, in the order they finish; in place of the
        result, the exception the task raised or that killed its worker (campaign tasks
        return records, so this is a bug or a lost worker, recorded as a crash)."""
        ...


class _Serial:
    """Tasks one after another in this process."""

    def map_unordered(
        self, fn: Callable[[Item], Out], items: Iterable[Item]
    ) -> Iterator[tuple[Item, Out | BaseException]]:
        for item in items:
            try:
                out: Out | BaseException = fn(item)
            except Exception as exc:  # as a Dask future's result() raises it
                out = exc
            yield item, out


class _Dask:
    """Tasks on a ``distributed`` client, yielded as they finish."""

    def __init__(self, client: Client) -> None:
        self.client = client

    def map_unordered(
        self, fn: Callable[[Item], Out], items: Iterable[Item]
    ) -> Iterator[tuple[Item, Out | BaseException]]:
        from distributed import as_completed

        futures = {self.client.submit(fn, item, pure=False, retries=0): item for item in items}
        try:
            for future in as_completed(futures):
                item = futures[future]
                try:
                    yield item, future.result()
                except Exception as exc:  # the task raised, or its worker died (KilledWorker)
                    yield item, exc
        finally:
            for future in futures:
                future.cancel()


@contextlib.contextmanager
def executor(
    scheduler: str | None = None, workers: int | None = None, serial: bool = False
) -> Iterator[Executor]:
    """The executor of the module docstring, torn down on exit."""
    if serial:
        yield _Serial()
        return
    from distributed import Client, LocalCluster

    if scheduler is not None:
        with Client(scheduler, timeout="30s") as client:
            yield _Dask(client)
        return
    n = workers or os.cpu_count() or 1
    os.environ.update({k: os.environ.get(k, v) for k, v in WORKER_ENV.items()})
    with (
        LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield _Dask(client)


#: A generation task: (envelope, family, seed, scene index, duration [s]).
GenerationJob = tuple[Envelope, str, int, int, float]


def _generate(job: GenerationJob) -> GeneratedScene | str:
    """A generation task: the scene, or why the envelope had no draw for it."""
    envelope, family, seed, index, duration = job
    try:
        return generate_scene(envelope, family, seed, index, duration)
    except EscortError as exc:
        return str(exc)


def _progress(console: Console, quiet: bool) -> Progress:
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("failed {task.fields[failed]}, collisions {task.fields[collisions]}"),
        TimeRemainingColumn(),
        console=console,
        disable=quiet,
    )


def _generation(store: CampaignStore, campaign: Campaign, ex: Executor, progress: Progress) -> int:
    """Phase 1: the scenes the directory does not hold yet."""
    missing = [i for i in range(campaign.n) if not store.has_scene(scene_stem(i))]
    task = progress.add_task("generating", total=len(missing), failed=0, collisions="-")
    failed = 0
    jobs: list[GenerationJob] = [
        (campaign.envelope, campaign.family, campaign.seed, i, campaign.duration) for i in missing
    ]
    for job, scene in ex.map_unordered(_generate, jobs):
        if isinstance(scene, GeneratedScene):
            store.write_scene(scene.stem, scene.text, scene.files, scene.params)
        else:
            failed += 1
            store.write_result(_generator_record(job, scene))
        progress.update(task, advance=1, failed=failed)
    return len(missing)


def _generator_record(job: GenerationJob, why: str | BaseException) -> dict[str, Any]:
    """The record of a scene the generator did not write: no draw inside the envelope
    (``why`` the generator's message), or the generator itself failed (an exception)."""
    _, family, seed, index, _ = job
    record: dict[str, Any] = {
        "stem": scene_stem(index),
        "params": {"family": family, "seed": seed, "index": index},
    }
    if isinstance(why, BaseException):
        return record | {
            "status": "crashed",
            "categories": ["generator crash"],
            "error": f"the generator failed: {type(why).__name__}: {why}",
        }
    return record | {
        "status": "rejected",
        "categories": ["generator: no draw inside the envelope"],
        "error": why,
    }


def _tally(record: dict[str, Any], counts: dict[str, int]) -> None:
    if record["status"] != "ok":
        counts["failed"] += 1
    if record["status"] == "collision":
        counts["collisions"] += 1


def _crash_record(task: SceneTask, exc: BaseException) -> dict[str, Any]:
    return {
        "stem": task.stem,
        "params": task.params,
        "status": "crashed",
        "categories": ["crash"],
        "error": f"the worker died: {type(exc).__name__}: {exc}",
    }


def _runs(store: CampaignStore, campaign: Campaign, ex: Executor, progress: Progress) -> int:
    """Phase 2: every scene without a record, streamed into results/."""
    stems = [scene_stem(i) for i in range(campaign.n)]
    todo = [s for s in stems if store.has_scene(s) and not store.has_result(s)]
    counts = {"failed": 0, "collisions": 0}
    for finished in store.records():
        _tally(finished, counts)
    task = progress.add_task(
        "running", total=len(todo), failed=counts["failed"], collisions=counts["collisions"]
    )
    tasks = []
    for stem in todo:
        text, extra, params = store.read_scene(stem)
        tasks.append(
            SceneTask(stem, text, extra, params, campaign.timeout_s, "never", str(store.runs))
        )
    for scene_task, returned in ex.map_unordered(run_scene, tasks):
        record = (
            _crash_record(scene_task, returned) if isinstance(returned, BaseException) else returned
        )
        store.write_result(record)
        _tally(record, counts)
        progress.update(task, advance=1, failed=counts["failed"], collisions=counts["collisions"])
    return len(todo)


#: Statuses whose run directory a campaign keeps (a timeout or a crash has none to keep).
KEPT_STATUSES = ("collision", "diverged", "lost control")


def kept_runs(records: list[dict[str, Any]], campaign: Campaign) -> list[str]:
    """The scenes whose run directories a campaign keeps: up to ``keep_per_class`` failures
    of each failure class (escort.campaign.results.kept_failures), then the worst scenes
    that did not fail (escort.campaign.results.worst), at most ``max_kept_runs`` in all
    (failures first: they are what the page explains)."""
    from escort.campaign.results import kept_failures, worst

    failures = [r for r in records if r["status"] in KEPT_STATUSES]
    chosen = kept_failures(failures, campaign.keep_per_class)
    chosen += worst(records, campaign.keep_worst)
    stems = list(dict.fromkeys(r["stem"] for r in chosen))
    return stems[: campaign.max_kept_runs]


def _keep_worst(store: CampaignStore, campaign: Campaign, ex: Executor, progress: Progress) -> int:
    """Phase 3: run directories of the failures and worst scenes :func:`kept_runs` picks;
    what workers that cannot see the directory do not write is run here."""
    records = {r["stem"]: r for r in store.records()}
    chosen = kept_runs(list(records.values()), campaign)
    wanted = {stem: records[stem] for stem in chosen if not records[stem].get("run_dir")}
    task = progress.add_task("keeping runs", total=len(wanted), failed="-", collisions="-")
    tasks = []
    for stem in sorted(wanted):
        text, extra, params = store.read_scene(stem)
        tasks.append(
            SceneTask(stem, text, extra, params, campaign.timeout_s, "always", str(store.runs))
        )
    kept, unseen = 0, []
    for scene_task, again in ex.map_unordered(run_scene, tasks):
        if isinstance(again, dict) and again.get("run_dir"):
            store.write_result(records[scene_task.stem] | {"run_dir": again["run_dir"]})
            kept += 1
        elif isinstance(again, dict) and again["status"] not in ("timeout", "crashed"):
            unseen.append(scene_task)
        progress.update(task, advance=1)
    for scene_task in unseen:  # workers without the directory: run here
        again = run_scene(scene_task)
        if again.get("run_dir"):
            store.write_result(records[scene_task.stem] | {"run_dir": again["run_dir"]})
            kept += 1
    return kept


def _warn_other_code(store: CampaignStore, code: str, console: Console) -> None:
    """Say so when finished records of the directory come from other code than ``code``
    (a resume after an edit): they are kept, and the page counts each version."""
    other = [r["stem"] for r in store.records() if r.get("code") != code]
    if other:
        console.print(
            f"[yellow]warning[/]: {store.root}: {len(other)} finished scene(s) were run by "
            f"other code than this escort ({code}); they are kept and not rerun. Give a new "
            "directory for a campaign of one version."
        )


def run_campaign(
    campaign: Campaign,
    out: Path | str,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    serial: bool = False,
    console: Console | None = None,
    quiet: bool = False,
) -> CampaignRun:
    """Run (or resume) ``campaign`` into the directory ``out`` (module docstring)."""
    from escort.campaign.page import write_page

    store = CampaignStore(out)
    code = source_digest()
    store.open(campaign.description() | {"n": campaign.n, "escort": __version__, "code": code})
    console = console or Console(stderr=True)
    _warn_other_code(store, code, console)
    with executor(scheduler, workers, serial) as ex, _progress(console, quiet) as progress:
        generated = _generation(store, campaign, ex, progress)
        ran = _runs(store, campaign, ex, progress)
        kept = _keep_worst(store, campaign, ex, progress)
    page = write_page(store)
    return CampaignRun(generated, ran, kept, page)
