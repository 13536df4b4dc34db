"""The model: what a patrol is and what a route costs (docs/MODEL.md).

``scenario`` (the sites, the base and its pads, the fleet, the planner's settings, read from TOML,
CSV or GeoJSON), ``geo`` (lat/lon and the local plane), ``wind`` and ``timing`` (how long a leg
takes), ``evaluate`` (the paper's equations: revisit gaps, waiting factors, difficulty level, the
objective). Pure; it imports only the leaves (``uavplan.errors``, ``uavplan.options``,
``uavplan.kernels``). Layers: docs/ARCHITECTURE.md.
"""
