"""Run configuration: the pydantic schema (physical units, one line per bad field) and YAML loading."""
