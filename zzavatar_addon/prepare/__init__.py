"""Avatar preparation without Blender: a bare humanoid mesh to the 25-joint template and skin weights."""
