"""One module per scene; the registry is the literal dict `SCENES` in `spd_sim._scenes.registry`."""
