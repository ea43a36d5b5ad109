"""What planners share: the problem view, path geometry, nearest neighbours and the path check."""
