"""Reference planners for the benchmarks (peers), not part of this planner.

:mod:`planner.peers.ompl_peer`: OMPL's RRT-Connect and BIT* over a Reeds-Shepp state
space (needs the optional ``ompl`` package: ``pip install 'scvx-parking[bench]'``).
"""
