"""The project's task runner, where the simulator's callers first found it: it lives in
``oal_description/cluster.py`` (every package may map tasks, the gait exports too)."""

from oal_description.cluster import ClusterError, Runner, map_ordered, runner

__all__ = ["ClusterError", "Runner", "map_ordered", "runner"]
