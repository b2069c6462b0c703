"""The functional core: pure numpy algorithms of the alliance formation (docs/algorithm.md §3-9).

Conventions for every array argument: shape ``(n_vehicles, dim)`` with ``dim`` 2 (horizontal
north, east) or 3 (north, east, down), SI units (m, m/s, m/s^2, s, rad), NED mission frame.
Nothing in this package does I/O, keeps time, logs or sleeps; callers pass the time and the
random generator in.
"""
