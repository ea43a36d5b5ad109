"""kat_ompl: the KAT kinodynamic aggressive trajectory planner as an OMPL planner."""
