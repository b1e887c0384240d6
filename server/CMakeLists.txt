# server: the coordinator (erpo-coordinator). Its libraries (replicator update, job logic,
# store, RPC layer) arrive with the engine and service issues.
