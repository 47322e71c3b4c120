"""Step plans, step metrics, the timing rules of step windows and step reports."""
