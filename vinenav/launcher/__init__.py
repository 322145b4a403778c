"""`vinenav up`: compose files as local processes."""
