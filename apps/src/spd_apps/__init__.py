"""spd_apps: the `spd` command."""
