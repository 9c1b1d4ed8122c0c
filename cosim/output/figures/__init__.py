"""Every PNG figure zts draws, one module a topic; matplotlib is set to Agg here, once.

``run`` (the paper's Fig. 1, 3, 10, 11 and 12 of a run, and the program), ``shape``
(``zts shape --plot``), ``design`` (a shaper's impulses and sensitivity), ``identify``
(the paper's Fig. 7 and 8), ``modes`` (a mode map) and ``sweep`` (a sweep's heat map).
"""

from __future__ import annotations

from typing import Any

__all__ = ["pyplot"]


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg back end (no screen needed), imported on first use."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
