"""Scenarios: the frozen dataclasses a scenario file describes, their validation and the loader."""
