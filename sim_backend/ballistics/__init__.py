"""Ball flight prediction, the racket impact and its inverse, the analytic racket planner, the launcher."""
