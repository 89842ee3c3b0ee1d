"""Vehicle definition (Tables 2.1-2.2) and MJCF generation (thesis §2.2-§2.3)."""
