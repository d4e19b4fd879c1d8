"""The global front end: a collision-free route for the whole car through any scene,
found by Hybrid A* (:mod:`planner.search.hybrid_astar`) on a distance field
(:mod:`planner.search.field`) with an obstacle-aware cost-to-go
(:mod:`planner.search.heuristic`). The planner warm-starts SCvx on its route."""

from planner.search.field import DistanceField, FastCollisionChecker
from planner.search.hybrid_astar import HybridAStar, SearchResult, SearchSettings, search_route

__all__ = ["DistanceField", "FastCollisionChecker", "HybridAStar", "SearchResult",
           "SearchSettings", "search_route"]
