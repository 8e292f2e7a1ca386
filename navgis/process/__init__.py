"""Processing stages: localisation, accumulation, terrain segmentation. Plain functions on values."""
