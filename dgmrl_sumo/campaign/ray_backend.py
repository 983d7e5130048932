"""The Ray backend: one Ray task per run, scheduled on the cluster by the campaign's resources.

Tasks, not Ray Tune. The grid is fixed (no search, no early stopping, no scheduler), and the
trainer already checkpoints and resumes exactly from its own last.pt in the run layout every
other command reads (<storage>/<scenario>/<method>/seed<k>/). Tune would add its own trial
folders, checkpoint protocol and reporting loop around that, and a dependency on ray[tune],
for nothing the grid needs. A task with `max_retries` gives what matters: placement by CPUs,
GPUs and memory, and a rerun when its worker or node dies; the rerun is the same `run_one`,
which resumes from last.pt on the shared storage. Exceptions raised by the run itself (a bug,
a bad setting) are not retried: they would fail again.

Ray is imported here only, so the rest of the package starts without it.
"""
from __future__ import annotations

from collections.abc import Callable

from dgmrl_sumo.campaign.spec import Campaign, RunSpec
from dgmrl_sumo.campaign.worker import one_line, read_state, run_one, write_state
from dgmrl_sumo.core.errors import UserInputError

GIB = 2**30


def _task(spec: RunSpec, torch_threads: int) -> dict:
    return run_one(spec, torch_threads)


def _check_feasible(ray, campaign: Campaign, gpus: float) -> None:
    """A run that no node can hold would wait forever: refuse it up front."""
    res = campaign.resources
    nodes = [n.get("Resources", {}) for n in ray.nodes() if n.get("Alive")]
    if not any(n.get("CPU", 0) >= res.cpus and n.get("GPU", 0) >= gpus and n.get("memory", 0) >= res.memory_gb * GIB
               for n in nodes):
        raise UserInputError(f"{campaign.path.name}: resources: no node of the Ray cluster has {res.cpus} CPUs, "
                             f"{gpus:g} GPUs and {res.memory_gb:g} GB of memory free for one run")


def run_ray(jobs: list[tuple[RunSpec, int]], campaign: Campaign, address: str | None,
            report: Callable[[RunSpec, str | None], None]) -> None:
    """Submit every (spec, torch_threads) job as a task; report(spec, error) as each ends.

    Uses the Ray instance this process has already started, if any; otherwise ray.init(address)
    (None: a local cluster on this machine, shut down at the end)."""
    import ray  # deferred: only this backend needs ray

    started = not ray.is_initialized()
    if started:
        # "local": a new instance here, never one some other program left running on this machine
        ray.init(address=address or "local", log_to_driver=True, include_dashboard=False)
    try:
        res = campaign.resources
        gpus = res.gpus if ray.cluster_resources().get("GPU", 0) > 0 else 0  # device auto then picks the GPU
        _check_feasible(ray, campaign, gpus)
        task = ray.remote(_task).options(num_cpus=res.cpus, num_gpus=gpus, memory=int(res.memory_gb * GIB),
                                         max_retries=campaign.retries, retry_exceptions=False)
        refs = {task.remote(spec, threads): spec for spec, threads in jobs}
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for ref in ready:
                spec = refs.pop(ref)
                try:
                    ray.get(ref)
                    report(spec, None)
                except ray.exceptions.RayTaskError:  # the run raised: run_one recorded the error
                    report(spec, read_state(spec.run_dir).get("error") or "failed")
                except ray.exceptions.RayError as exc:  # its worker or node died more than `retries` times
                    error = f"Ray gave up after {campaign.retries} retries: {one_line(exc)}"
                    write_state(spec.run_dir, state="failed", error=error)
                    report(spec, error)
    finally:
        if started:
            ray.shutdown()
