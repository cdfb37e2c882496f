"""Reading scenario files: TOML input, the loader and its one-line errors."""
