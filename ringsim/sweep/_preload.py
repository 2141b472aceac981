"""Imported by a process pool's forkserver before it forks the workers: loads the simulator and
its compiled kernel once, so every worker starts with them in memory instead of loading them
itself."""

from .tasks import warm_up

__all__ = []

warm_up()
