# worker: the rollout engine and erpo-worker. They arrive with the engine and service issues.
