"""Frame selection: strings (``--frames 10:50:2``) parsed into Python slices, and evenly spread positions."""

from __future__ import annotations

import numpy as np

from fls3d.data.errors import DatasetError

__all__ = ["parse_frame_slice", "spread_positions"]


def parse_frame_slice(text: str) -> slice:
    """Parse ``"START:STOP:STEP"`` (Python slice syntax, parts optional) or a single index ``"N"``.

    Examples: ``"10:50:2"`` -> ``slice(10, 50, 2)``, ``":20"`` -> ``slice(None, 20)``, ``"::5"`` ->
    ``slice(None, None, 5)``, ``"7"`` -> ``slice(7, 8)``, ``"-1"`` -> ``slice(-1, None)``. Indices count frames
    (clouds paired with a ping), negative ones from the end.

    Raises:
        DatasetError: empty text, more than three parts, a part that is not an integer, or a zero step.
    """
    stripped = text.strip()
    if not stripped:
        raise DatasetError("frame selection is empty; expected START:STOP:STEP, e.g. 10:50:2, or an index")
    parts = stripped.split(":")
    if len(parts) > 3:
        raise DatasetError(f"frame selection {text!r} has {len(parts)} parts; expected at most START:STOP:STEP")
    values: list[int | None] = []
    for name, part in zip(("start", "stop", "step"), parts, strict=False):
        part = part.strip()
        if not part:
            values.append(None)
            continue
        try:
            values.append(int(part))
        except ValueError as error:
            raise DatasetError(f"frame selection {text!r}: {name} {part!r} is not an integer") from error
    if len(values) == 1:
        index = values[0]
        assert index is not None
        return slice(index, index + 1 if index != -1 else None)
    if len(values) == 3 and values[2] == 0:
        raise DatasetError(f"frame selection {text!r}: step must not be zero")
    return slice(*values)


def spread_positions(count: int, wanted: int) -> list[int]:
    """At most ``wanted`` positions of ``range(count)``, evenly spread from the first to the last (all of them when
    ``count <= wanted``), sorted and distinct: the frames a stage samples over a recording."""
    if count <= wanted:
        return list(range(count))
    return sorted(set(np.linspace(0, count - 1, wanted).round().astype(int).tolist()))
