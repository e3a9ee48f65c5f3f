"""
``amb sweep``: parameter grids and Monte Carlo runs of the in-process loop on Dask.

``axes`` turns the options into points (validated as ``-p`` is), ``point`` runs one point
where a worker runs it, ``runner`` sends the points to a Dask cluster in batches, ``store``
keeps the sweep folder (description, rows as they finish, the tables), ``plots`` draws the
pages and ``command`` is the command line.
"""
