"""Reading a plan: what late swaps do to it, whether it is safe to fly, and the report.

``simulate`` (the patrol flown with swap delays, Monte Carlo), ``safety`` (slack, crossing legs at
one altitude, landings close in time and place) and ``report`` (report.md and its plots). It
imports the planning layer and below. Layers: docs/ARCHITECTURE.md.
"""
