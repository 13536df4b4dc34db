"""The planners: one UAV's route and the fleet's split (docs/MODEL.md §7–10).

``aciga`` (the paper's path planner), ``baselines`` (GA, OACO, exhaustive), ``solvers`` (one entry,
``solve``), ``warm`` (warm-started routes), ``allocate`` (improved K-means and the balanced
allocator, fewest UAVs, replanning), ``alternatives`` (what would fit when a replan cannot),
``plan`` (the plan and plan.json), ``failures`` (a plan's misses in words) and
``compile_kernels`` (compiles the kernels once per install). Pure but for plan.json's reading and
writing; it imports the model and the leaves. Layers: docs/ARCHITECTURE.md.
"""
