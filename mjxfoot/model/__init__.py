"""Model stack: MS-Human-700 lower body, the foot mesh, and the rigid/flex/flex-native variants."""
