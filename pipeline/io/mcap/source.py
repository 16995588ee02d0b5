"""A channel's MCAP address: ``source = "TOPIC:FIELD"``.

The topic is everything before the last ``:`` (topics may hold ``:``), the
field everything after it (a dotted path into the message, e.g. ``accel.y``).
"""

from __future__ import annotations


def split_topic_field(source: str) -> tuple[str, str] | None:
    """``(topic, field)`` of a ``TOPIC:FIELD`` source; None when either part is empty.

    Examples
    --------
    >>> split_topic_field("/bogie1/frame/accel:y")
    ('/bogie1/frame/accel', 'y')
    >>> split_topic_field("bf1_lat") is None
    True
    """
    topic, sep, field = source.rpartition(":")
    return (topic, field) if sep and topic and field else None
