"""Pipeline orchestration and the HTML/Markdown report (issue: the main job)."""
