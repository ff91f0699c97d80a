"""The cell's services as processes: their entry points (sim, controllers), the launcher and
its supervisor (``cell up``), the fused runner (everything in one process), the router,
introspection of a running cell and the compose file."""
