"""The turbulence series' grid sizes (planquad.sim.turbulence), importable without the filters:
the scenario layer's limits (planquad.scenario.cost) count a run's Dryden points from them
before any turbulence is built, and a run without turbulence never loads the filters' module
(issue 25, item 3: start-up)."""

MAX_POINTS = 10_000_000          # grid points the cache may hold: 160 MB of [u, w]
CHUNK = 4096                     # grid points generated at a time, on fixed boundaries
