"""`campaign run | status | export`: what to run, on which backend, with how many threads."""
from __future__ import annotations

import os
from pathlib import Path

from dgmrl_sumo.campaign.local import run_local
from dgmrl_sumo.campaign.ray_backend import run_ray
from dgmrl_sumo.campaign.spec import Campaign, RunSpec, load_campaign, select_runs
from dgmrl_sumo.campaign.status import campaign_status, totals_line, write_status
from dgmrl_sumo.core.config import AUTO_THREADS_MAX
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.paths import display

BACKENDS = ("local", "ray")


def local_threads(parallel: int) -> int:
    """torch threads per run so that `parallel` runs share this machine's CPUs without oversubscribing."""
    return max(1, min(AUTO_THREADS_MAX, len(os.sched_getaffinity(0)) // parallel))


def run_campaign(campaign: Campaign, parallel: int = 1, backend: str = "local", address: str | None = None,
                 reproduce: bool = False) -> int:
    """Train and evaluate every run of the campaign that is not done (with `reproduce`, also those
    done only as a committed export, into the storage); 0 if all ended well, else 1."""
    if parallel < 1:
        raise UserInputError(f"--parallel: must be >= 1, got {parallel}")
    if backend not in BACKENDS:
        raise UserInputError(f"--backend: unknown value {backend!r} (choose from {', '.join(BACKENDS)})")
    if address is not None and backend != "ray":
        raise UserInputError("--address: only with --backend ray")
    statuses = campaign_status(campaign)
    todo = [s.spec for s in statuses if s.state in ("pending", "failed") or (reproduce and s.committed)]
    busy = [s for s in statuses if s.state == "running"]
    for s in busy:
        print(f"campaign: {s.spec.name}: already running {s.note}, left alone")
    if not todo:
        write_status(campaign, statuses)
        print(f"campaign {campaign.name}: nothing to do; {totals_line(statuses)}")
        return 0
    threads = campaign.resources.cpus if backend == "ray" else local_threads(parallel)
    where = "Ray" if backend == "ray" else f"this machine, {parallel} at a time"
    used = sorted({spec.torch_threads(threads) for spec in todo})  # a file's own torch_threads wins
    print(f"campaign {campaign.name}: {len(todo)} of {len(statuses)} runs to train or evaluate on {where} "
          f"(torch_threads {'/'.join(map(str, used))}); runs in {display(campaign.storage)}")
    failed: list[str] = []

    def report(spec: RunSpec, error: str | None) -> None:
        if error:
            failed.append(spec.name)
        print(f"campaign: {spec.name}: {'FAILED: ' + error if error else 'done'}", flush=True)

    jobs = [(spec, threads) for spec in todo]
    if backend == "ray":
        run_ray(jobs, campaign, address, report)
    else:
        run_local(jobs, parallel, report)
    path, _ = write_status(campaign)
    print(f"campaign {campaign.name}: {totals_line(campaign_status(campaign))} (table: {display(path)})")
    if failed:
        print(f"campaign {campaign.name}: {len(failed)} failed: {', '.join(failed)}; "
              "`campaign run` again retries them (an interrupted run resumes from its last.pt)")
    return 1 if failed else 0


def export_campaign(campaign: Campaign, to: Path) -> list[Path]:
    """Copy every done run to <to>/<scenario>/<method>/seed<k>/ in the small committed form: config,
    training log, prior, the evaluated checkpoint without replay buffer or optimiser moments, and
    its evaluation. A folder already there is replaced."""
    from dgmrl_sumo.evaluation.evaluate import export_evaluated_run  # deferred: torch

    written = []
    for status in campaign_status(campaign):
        spec = status.spec
        if status.state != "done":
            print(f"campaign: {spec.name}: not exported ({status.state})")
            continue
        if status.committed:
            print(f"campaign: {spec.name}: not exported (done only as {display(status.committed)})")
            continue
        target = to / spec.scenario / spec.method / spec.run_dir.name
        export_evaluated_run(spec.run_dir, target)
        print(f"campaign: {spec.name}: exported to {display(target)}")
        written.append(target)
    return written


def main_run(args) -> int:
    campaign = select_runs(load_campaign(args.file, storage=args.storage, device=args.device), args.only)
    return run_campaign(campaign, parallel=args.parallel, backend=args.backend, address=args.address,
                        reproduce=args.reproduce)


def main_status(args) -> int:
    path, text = write_status(select_runs(load_campaign(args.file, storage=args.storage), args.only))
    print(text)
    print(f"wrote {display(path)}")
    return 0


def main_export(args) -> int:
    campaign = select_runs(load_campaign(args.file, storage=args.storage), args.only)
    written = export_campaign(campaign, Path(args.to) if args.to else campaign.committed)
    print(f"campaign {campaign.name}: exported {len(written)} of {len(campaign.runs)} runs")
    return 0
