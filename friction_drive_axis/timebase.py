"""
The one conversion between integer-nanosecond stamps and seconds.

Stamps (ROS ``builtin_interfaces/Time``, plan step times, servo ticks ``k * period_ns``) are
integer nanoseconds everywhere; code that needs seconds converts with :func:`ns_to_s`, so the
simulation, the live step metrics and the bag analysis get the same floating-point values from
the same stamps (``ns / 1e9`` is correctly rounded; ``ns * 1e-9`` is not).
"""

NS_PER_S = 1_000_000_000


def ns_to_s(ns):
    """Return seconds for integer nanoseconds (a number or a numpy array)."""
    return ns / 1e9


def s_to_ns(seconds: float) -> int:
    """Return the nearest integer nanoseconds for seconds."""
    return round(seconds * 1e9)
