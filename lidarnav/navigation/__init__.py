"""Navigation: the Navigator composes localisation, global planning and local control."""
