"""2D scan-to-map matching in the hector_mapping style (see the localisation issue)."""
