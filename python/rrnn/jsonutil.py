"""JSON conversion shared by the CLI's --json output and the MCAP log."""

from __future__ import annotations

import math

import numpy as np


def json_safe(value):
    """Plain JSON types; non-finite floats become null, since JSON has no NaN or infinity."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value
