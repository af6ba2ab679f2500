"""Pictures: the meshcat viewer (meshcat), 2-D figures (plots), 3-D scene pictures (plots3d)."""
