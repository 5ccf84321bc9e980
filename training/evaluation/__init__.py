"""Evaluation of the skill level on the drill (training.drill): the metrics, the report and the contact
sheets (python -m training evaluate-skills)."""
