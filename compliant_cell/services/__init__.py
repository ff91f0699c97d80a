"""Process entry points (sim, controllers, launcher) and the fused runner."""
