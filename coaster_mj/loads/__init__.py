"""Joint-load validation, sampling and loadcases (thesis §2.8, §3.1, App. K)."""
