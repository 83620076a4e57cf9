"""The semantic parametric map: element point clouds, association, primitive fitting, quality."""
