"""YAML scenarios: safe loading, two-stage validation, overrides (issue 3, in progress)."""

from dem_core.scenario.loader import ScenarioError, apply_overrides, load_file, load_text
from dem_core.scenario.models import Scenario, check_file, validate

__all__ = ["ScenarioError", "Scenario", "load_file", "load_text", "apply_overrides",
           "validate", "check_file"]
