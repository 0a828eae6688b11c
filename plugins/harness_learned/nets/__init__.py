"""The learned methods' networks as torch modules whose state dicts equal the
published checkpoints' (load them with ``strict=True``). Importing a module
here needs torch; the policies import them only when a run starts."""
