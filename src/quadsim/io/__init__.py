"""Files in and out: TOML input, the scenario loader and its one-line errors, the run folder."""
