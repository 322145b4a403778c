"""The field map (lanes as surveyed), how it is made on site, and the geodesy (WGS84 <-> ENU)."""
