"""Study trials on a Ray cluster (the optional extra ``ray``: ``pip install
'gazeguide[ray]'``). Each trial is one Ray task running the same
:func:`app.study.execute.execute_trial` as a local worker, so the same job gives the
same outcome wherever it runs. Traces are written where the task runs: on a cluster
that is the worker's disk unless ``runs/`` is a shared folder.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

from app.study.execute import TrialJob, TrialOutcome, execute_trial


class RayUnavailable(RuntimeError):
    """Ray is not installed (the extra ``ray``)."""


def _ray():
    try:
        import ray
    except ModuleNotFoundError as exc:  # an optional third-party extra, not our module
        raise RayUnavailable(
            "--ray needs Ray: pip install 'gazeguide[ray]' (the optional extra 'ray')"
        ) from exc
    return ray


def connect(address: str):
    """Join the cluster at ``address`` (``"local"``: start a local Ray instance)."""
    ray = _ray()
    if not ray.is_initialized():
        kwargs = {"include_dashboard": False, "log_to_driver": False}
        if address == "local":
            ray.init(**kwargs)
        else:
            ray.init(address=address, **kwargs)
    return ray


def ray_executor(
    jobs: Iterator[TrialJob],
    address: str,
    max_in_flight: int,
    *,
    on_submit: Callable[[TrialJob], None] = lambda job: None,
) -> Iterator[TrialOutcome]:
    """Outcomes of ``jobs`` run as Ray tasks, at most ``max_in_flight`` at once (at least
    the cluster's CPU count), in the order they finish."""
    ray = connect(address)
    remote = ray.remote(num_cpus=1)(execute_trial)
    limit = max(max_in_flight, int(ray.cluster_resources().get("CPU", 1)))
    in_flight: list = []
    pending = iter(jobs)
    try:
        while True:
            while len(in_flight) < limit:
                job = next(pending, None)
                if job is None:
                    break
                on_submit(job)
                in_flight.append(remote.remote(job))
            if not in_flight:
                return
            done, in_flight = ray.wait(in_flight, num_returns=1)
            for ref in done:
                yield ray.get(ref)
    finally:
        for ref in in_flight:
            ray.cancel(ref)
