"""Clast shapes: scanned meshes, shape indices (paper Eq. 1-6), clump templates (Eq. 7),
synthetic crushed-rock meshes and gradations.  Nothing here is imported by the stepping
loop; scipy and trimesh are loaded only when these tools are used."""
