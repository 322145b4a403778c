"""RTK waypoint navigation along the surveyed lanes: the data-collection driver and the RTK reference trial."""
