"""The experiment layer's lowest piece: the error of a scenario that cannot be read or checked.

Kept apart from the parser (cosim.experiment.scenario) so that the modules the parser uses
(the plant port map, the variant registry) can raise it without importing the parser.
"""

from __future__ import annotations

from zts_fmu.errors import ZtsError

__all__ = ["ScenarioError"]


class ScenarioError(ZtsError, ValueError):
    """A scenario file or override is invalid; the message names the key."""
