"""The input checks the adapters and applications share with the core, as public names.

The core's own checks live in a private module; these are the ones code outside the core needs
(a path argument, the bound on coordinates that a damaged recording's bytes can exceed).
"""

from __future__ import annotations

from typing import Any

from ._validation import MAX_COORDINATE, as_float_array, check_path, check_positive
from ._validation import beyond_coordinates as _beyond

__all__ = ["MAX_COORDINATE", "beyond_coordinates", "check_path", "check_positive"]


def beyond_coordinates(values: Any) -> bool:
    """Tell whether ``values`` hold an infinity or a number beyond ±:data:`MAX_COORDINATE` (NaN does not count).

    Parameters
    ----------
    values : array_like
        Coordinates, metres.

    Returns
    -------
    bool
        As above.

    Examples
    --------
    >>> beyond_coordinates([0.0, float("nan")]), beyond_coordinates([1e200])
    (False, True)
    """
    arr = as_float_array(values, "values")
    return _beyond(arr) if arr.size else False
