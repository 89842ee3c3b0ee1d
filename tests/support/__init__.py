"""Builders shared by the tests (no test functions): small FE models, thesis-table fixtures,
tracks. The tests get them through the fixtures of tests/conftest.py; a module imports from
here only what it needs at import time (constants in its own helpers, parametrize values)."""
