"""A match: the loop that plays points (`loop.simulate`), ITTF rules and the referee."""
