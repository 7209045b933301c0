"""The 3D view: the helicopter's meshes, its pose driven by the live state, the rig's limits marked on it, and the camera's framing."""
