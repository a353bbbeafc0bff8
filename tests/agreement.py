"""The step agreement measure of the compiled path's tests: escort.experiments.paths's, the
one the lockstep comparison of whole runs uses."""

from escort.experiments.paths import TOL, conditioning, disagreements, numeric_leaves

__all__ = ["TOL", "conditioning", "disagreements", "numeric_leaves"]
