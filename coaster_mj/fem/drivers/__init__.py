"""The FE stage drivers, one per stage: each reads its inputs, calls the FE library and writes
its result directory (``summary.json`` and files). Static (thesis §3.3-§3.4), modal (§3.6.1),
transient (§3.5-§3.6) and fatigue (§5: recommended, not made in the thesis)."""
