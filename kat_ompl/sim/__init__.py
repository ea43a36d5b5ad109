"""Closed-loop execution of planned flights in RotorPy (``kat fly``).

Vehicle mapping (``vehicle``), disturbance models (``disturbances``), the
tracking controller (``controller``), trials with FCL contact checks
(``execute``), statistics and files (``summary``), the figure (``figure``).

RotorPy is an optional dependency (``pip install 'kat_ompl[sim]'``), imported
only when a trial runs.
"""
