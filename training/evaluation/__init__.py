"""Evaluation of the skill level: the drill, the metrics and the report (python -m training evaluate-skills)."""
