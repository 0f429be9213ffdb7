"""Dataset generation at scale: work units, shards, backends, the zarr store, torch Dataset."""
