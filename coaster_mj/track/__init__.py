"""Track layer: NoLimits 2 CSV, rail heartlines, arc-length splines, sections, layout builder (thesis §2.1, §2.3.2, App. C, D)."""
