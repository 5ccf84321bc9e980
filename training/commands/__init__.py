"""The bodies of `python -m training`'s commands (training/__main__.py parses the arguments): the smoke
task, imitation, the bandit learners (ball control, mixer) and the skill evaluation."""
