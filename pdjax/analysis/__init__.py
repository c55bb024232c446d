"""Reading results: the paper's hypotheses, the three-horizon study, plots.

``runs`` reads a results file, ``images`` puts its snapshots on the full grid, ``metrics``
measures them, ``lattice`` gives the simulated lattice's ``E``, ``nu`` and ``Gc``,
``summary`` gathers a study's numbers and ``table`` writes them as Markdown; ``strains``
(hypotheses from the bond strains), ``energy_release`` (the kinetic relation), ``study``
(running the study) and ``plotting`` (figures)."""
