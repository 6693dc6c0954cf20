"""The env modules; each one's docstring is its doc page."""
