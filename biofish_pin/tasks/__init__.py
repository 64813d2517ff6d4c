"""The tasks: the paper's tracking study (:mod:`.paper`) and free swimming (:mod:`.swim`).

These are the only modules (with the vehicle data in :mod:`biofish_pin.vehicles`) that may
know a particular vehicle; everything below them reads the vehicle it is given.
"""
