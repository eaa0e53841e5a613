"""The fbr dashboard (served by ``panel serve app``)."""
