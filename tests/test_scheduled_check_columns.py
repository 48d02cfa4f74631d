"""``scheduled_check`` on a V-h grid: each speed's column stops at its first untrimmable altitude (the throttle
limit), so a lower altitude listed after it is not checked; given as ``points``, every trimmable one is."""
from hsv_casadi.control.scheduled_check import scheduled_check

V = 4590.28  # the nominal speed: trimmable at 33.5 and 30 km, above the throttle ceiling at 80 km


def test_a_column_stops_at_its_first_untrimmable_altitude():
    rows = scheduled_check(speeds=[V], altitudes=[33528.0, 80000.0, 30000.0])
    assert {(r.V, r.h) for r in rows} == {(V, 33528.0)}
    listed = scheduled_check(points=[(V, 33528.0), (V, 80000.0), (V, 30000.0)])
    assert {(r.V, r.h) for r in listed} == {(V, 33528.0), (V, 30000.0)}
    assert [r.name for r in listed if r.h == 33528.0] == [r.name for r in rows]
