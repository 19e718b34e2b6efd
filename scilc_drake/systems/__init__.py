"""Drake systems: the robot from its URDF (robot, arm), one LeafSystem per file,
Meshcat (visualization). Imports the core only."""
