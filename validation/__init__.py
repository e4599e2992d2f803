"""validation: comparison reports of netmodel against DEM (HTML with off-screen renders)."""
