"""Built-in scenarios, one TOML file each; usable by name wherever a scenario file is."""
