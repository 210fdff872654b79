"""Project-wide pytest set-up.

Hypothesis' per-example deadline is a timed assertion: on a shared, loaded 2-core machine (or in
the emulated rig guest) a correct example can take longer than 200 ms, so the deadline is off;
speed is measured by `make bench`, not by tests.
"""
from hypothesis import settings

settings.register_profile("allegro", deadline=None, print_blob=True)
settings.load_profile("allegro")
